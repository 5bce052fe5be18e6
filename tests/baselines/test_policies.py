from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrpp_bench
from mrpp_bench.baselines import make_policy
from mrpp_bench.baselines.policies import (
    AStarPolicy,
    DStarLitePolicy,
    _avoid_kernel,
    move_to_action,
)
from mrpp_bench.experiments.runner import run_episode


@pytest.mark.parametrize(
    ("target", "heading", "absolute", "relative"),
    [
        ((4, 5), 0, 0, 4),
        ((3, 5), 0, 1, 0),
        ((4, 4), 0, 3, 1),
        ((4, 6), 0, 4, 2),
        ((5, 5), 0, 2, 3),
        ((4, 6), 1, 4, 1),
        ((3, 5), 3, 1, 1),
    ],
)
def test_move_to_action(target, heading, absolute, relative):
    assert move_to_action((4, 5), target, heading, "absolute") == absolute
    assert move_to_action((4, 5), target, heading, "relative") == relative


@pytest.mark.parametrize("method", ["astar", "dstar_lite", "prioritized"])
def test_planners_solve_static_episodes_without_collisions(method):
    for seed in range(4):
        result = run_episode("mrpp/PaperStatic-v0", make_policy(method), seed)
        assert result.episode.success, (method, seed)
        assert result.episode.collisions_robot == result.episode.collisions_wall == 0
        for row in result.robots:
            assert row.expansions > 0
            assert row.path_length >= row.optimal_length
            assert row.bypasses <= row.replans
        assert result.episode.search_range_planner > 0


def test_astar_paths_are_optimal_alone():
    env = mrpp_bench.make("mrpp/PaperStatic-v0", num_robots=1)
    for seed in range(5):
        result = run_episode(env, make_policy("astar"), seed)
        row = result.robots[0]
        assert row.reached and row.path_length == row.optimal_length == row.steps
        assert row.replans == row.bypasses == 0  # the first plan is neither


@pytest.mark.parametrize("method", ["astar", "dstar_lite", "prioritized", "random"])
def test_same_seed_same_metrics(method):
    a = run_episode("mrpp/PaperDynamic-v0", make_policy(method), 7)
    b = run_episode("mrpp/PaperDynamic-v0", make_policy(method), 7)

    def strip(rows):
        return [{k: v for k, v in r.as_dict().items() if k != "decision_ms"} for r in rows]

    assert strip(a.robots) == strip(b.robots)


def test_dstar_lite_replans_around_moving_obstacles():
    replans = bypasses = 0
    for seed in range(6):
        result = run_episode("mrpp/PaperDynamic-v0", make_policy("dstar_lite"), seed)
        replans += result.episode.replans
        bypasses += result.episode.bypasses
        assert result.episode.reached_fraction == 1.0
    assert replans > 0 and 0 < bypasses <= replans


def swap_env(tmp_path, rows=(".....", ".....")):
    """Two robots that swap the ends of the top row of an open map."""
    height, width = len(rows), len(rows[0])
    (tmp_path / "m.map").write_text(
        f"type octile\nheight {height}\nwidth {width}\nmap\n" + "\n".join(rows) + "\n"
    )
    last = width - 1
    (tmp_path / "m.scen").write_text(
        "version 1\n"
        f"0\tm.map\t{width}\t{height}\t0\t0\t{last}\t0\t{last}\n"
        f"0\tm.map\t{width}\t{height}\t{last}\t0\t0\t0\t{last}\n"
    )
    return mrpp_bench.make(
        "mrpp/MovingAI-v0",
        map_path=str(tmp_path / "m.map"),
        scen_path=str(tmp_path / "m.scen"),
        num_robots=2,
        max_steps=256,
    )


@pytest.mark.parametrize("method", ["astar", "dstar_lite", "prioritized"])
def test_head_on_swap_on_an_open_2x5_grid_is_solved(tmp_path, method):
    """Each robot starts on the other's goal: single-robot planners used to wait for ever."""
    result = run_episode(swap_env(tmp_path), make_policy(method), 0)
    assert result.episode.success, method
    assert result.episode.makespan <= 12
    assert result.episode.collisions_robot == 0
    if method != "prioritized":
        # Only one robot needs to swerve; its recovery counts as a replan.
        assert sorted(row.replans for row in result.robots) == [0, 1]


def test_no_detour_means_no_recovery_success(tmp_path):
    """In a one-row corridor there is no way round: robots wait, nobody passes through."""
    result = run_episode(swap_env(tmp_path, rows=(".....",)), make_policy("astar"), 0)
    assert not result.episode.success
    assert result.episode.collisions_robot == 0


@pytest.mark.parametrize("method", ["astar", "dstar_lite"])
def test_single_robot_planners_bring_crowds_home(method):
    """Random-32x32-16r-v0: 16 robots, distinct goals; head-on meetings used to deadlock."""
    env = mrpp_bench.make("mrpp/Random-32x32-16r-v0")
    rows = [row for seed in range(10) for row in run_episode(env, make_policy(method), seed).robots]
    assert sum(row.reached for row in rows) >= 0.95 * len(rows)


@pytest.mark.parametrize("method", ["astar", "dstar_lite"])
def test_no_livelock_with_bouncing_obstacles(method):
    """PaperDynamic: a robot waiting in front of a bouncing obstacle that shuttles off it used
    to wait for ever although a detour existed (seeds 6 and 17 among these)."""
    env = mrpp_bench.make("mrpp/PaperDynamic-v0")
    for seed in range(40):
        assert run_episode(env, make_policy(method), seed).episode.success, (method, seed)


def test_dstar_lite_sense_robots_keeps_robots_in_the_map():
    env = mrpp_bench.make("mrpp/Random-16x16-4r-v0")
    plain = run_episode(env, make_policy("dstar_lite"), 1)
    sensing = run_episode(env, make_policy("dstar_lite", sense_robots=True), 1)
    # With no moving obstacles, a plain robot's map only changes on a recovery; a sensing
    # robot's changes whenever another robot moves.
    assert sensing.episode.replans > plain.episode.replans


def test_prioritized_reports_its_heuristic_table_as_searched():
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    manhattan = run_episode(env, make_policy("prioritized"), 0)
    table = run_episode(env, make_policy("prioritized", heuristic="distance"), 0)
    free = int((~(env.state()[0] > 0)).sum())
    # The BFS table touches every cell reachable from the shared goal.
    assert table.episode.search_range_planner >= 0.9 * free
    assert manhattan.episode.search_range_planner < table.episode.search_range_planner
    with pytest.raises(ValueError, match="heuristic"):
        make_policy("prioritized", heuristic="euclid")


def test_planners_work_with_absolute_actions_and_local_views():
    env = mrpp_bench.make("mrpp/Random-16x16-4r-v0")
    for method in ("dstar_lite", "prioritized"):
        result = run_episode(env, make_policy(method), 3)
        assert result.episode.reached_fraction == 1.0, method
    result = run_episode(env, make_policy("astar"), 3)
    assert result.episode.collisions_robot == 0 and result.env_id == "mrpp/Random-16x16-4r-v0"
    assert result.episode.reached_fraction == 1.0


def test_unknown_method():
    with pytest.raises(ValueError, match="unknown method 'dqn'"):
        make_policy("dqn")


def test_searched_cells_match_expansions_for_astar():
    result = run_episode("mrpp/PaperOpen-v0", make_policy("astar"), 0)
    for agent, robot in result.trace.robots.items():
        searched = np.concatenate(robot.searched_per_step)
        assert len(searched) == robot.expansions, agent


def test_dstar_lite_reports_its_reset_plan_in_the_first_step():
    env = mrpp_bench.make("mrpp/PaperDynamic-v0")
    observations, infos = env.reset(seed=2)
    policy = make_policy("dstar_lite")
    policy.reset(env, observations, infos, 2)
    at_reset = {agent: len(policy._pending[agent]) for agent in infos}
    policy.act(observations, infos)
    for agent in infos:
        assert len(policy.searched[agent]) >= at_reset[agent] > 0


@pytest.mark.parametrize("cls", [AStarPolicy, DStarLitePolicy])
def test_planner_policies_refuse_8_connected_plans_the_world_cannot_follow(cls):
    with pytest.raises(ValueError, match="connectivity=8: the world moves robots in 4"):
        cls(connectivity=8)


@pytest.mark.parametrize("method", ["astar", "dstar_lite"])
def test_head_on_the_larger_index_swerves_after_exactly_patience_steps(method, tmp_path):
    # Two robots meet head-on in the top row of a 2x4 grid. Both wait; after PATIENCE steps
    # without progress the larger index (robot_1) plans around, the other keeps its path.
    from mrpp_bench.baselines.policies import _SingleRobotPlanner

    (tmp_path / "g.map").write_text("type octile\nheight 2\nwidth 4\nmap\n....\n....\n")
    (tmp_path / "g.map.scen").write_text(
        "version 1\n0\tg.map\t4\t2\t0\t0\t3\t0\t3\n0\tg.map\t4\t2\t3\t0\t0\t0\t3\n"
    )
    env = mrpp_bench.make(
        "mrpp/MovingAI-v0",
        map_path=str(tmp_path / "g.map"),
        scen_path=str(tmp_path / "g.map.scen"),
        max_steps=40,
    )
    result = run_episode(env, make_policy(method), 0)
    assert result.episode.success
    first, second = result.trace.robots["robot_0"].cells, result.trace.robots["robot_1"].cells
    patience = _SingleRobotPlanner.PATIENCE
    # Step 1 both advance; then robot_1 waits PATIENCE steps and steps down at the next.
    assert second[1 : 2 + patience] == [(0, 2)] * (1 + patience)
    assert second[2 + patience] == (1, 2)
    assert all(cell[0] == 0 for cell in first)  # robot_0 never leaves its row
    robots = {m.agent: m for m in result.robots}
    assert robots["robot_0"].replans == 0 and robots["robot_1"].replans == 1


def test_give_way_takes_the_free_neighbour_farthest_from_moving_obstacles_ties_in_order():
    policy = AStarPolicy()
    state = np.zeros((4, 5, 5), dtype=np.float32)
    # Nothing moves: every free neighbour ties, the first of up, down, left, right wins.
    assert policy._give_way((2, 2), state) == (1, 2)
    state[0, 1, 2] = 1.0  # a wall above
    assert policy._give_way((2, 2), state) == (3, 2)
    state[2, 3, 2] = 1.0  # a robot below
    assert policy._give_way((2, 2), state) == (2, 1)
    # A moving obstacle at (0, 0): left (2, 1) is 3 from it, right (2, 3) is 5 away.
    state[1, 0, 0] = 1.0
    assert policy._give_way((2, 2), state) == (2, 3)
    # Every neighbour held or threatened: stay.
    state[2, 2, 1] = state[2, 2, 3] = 1.0
    assert policy._give_way((2, 2), state) == (2, 2)


def _avoid_cells_numpy(cell, goal, state, radius):
    """The recovery's avoided cells as written before they were compiled (the oracle)."""
    height, width = state.shape[1:]
    r0, r1 = max(cell[0] - radius, 0), min(cell[0] + radius + 1, height)
    c0, c1 = max(cell[1] - radius, 0), min(cell[1] + radius + 1, width)
    rows, cols = np.mgrid[r0:r1, c0:c1]
    near = np.abs(rows - cell[0]) + np.abs(cols - cell[1]) <= radius
    moving = (state[1, r0:r1, c0:c1] > 0) & near
    avoid = ((state[2, r0:r1, c0:c1] > 0) & near) | moving
    for r, c in np.argwhere(moving).tolist():
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            if 0 <= r + dr < r1 - r0 and 0 <= c + dc < c1 - c0:
                avoid[r + dr, c + dc] = True
    avoid &= ~(state[0, r0:r1, c0:c1] > 0)
    out = np.argwhere(avoid) + np.array([r0, c0])
    keep = [(r, c) for r, c in out.tolist() if (r, c) != tuple(cell) and (r, c) != tuple(goal)]
    return np.array(keep, dtype=np.int64).reshape(-1, 2)


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    height=st.integers(1, 12),
    width=st.integers(1, 12),
    radius=st.integers(0, 4),
)
def test_recovery_avoids_exactly_the_cells_it_did_before_compiling(seed, height, width, radius):
    """Robots and moving obstacles within the radius, the box cells next to those obstacles,
    never a wall, the robot's cell or its goal, in row-major order: as the numpy version."""
    rng = np.random.default_rng(seed)
    state = (rng.random((3, height, width)) < [[[0.2]], [[0.15]], [[0.3]]]).astype(np.float32)
    cell = (int(rng.integers(height)), int(rng.integers(width)))
    goal = (int(rng.integers(height)), int(rng.integers(width)))
    ours = _avoid_kernel(state, cell[0], cell[1], goal[0], goal[1], radius)
    np.testing.assert_array_equal(ours, _avoid_cells_numpy(cell, goal, state, radius))
