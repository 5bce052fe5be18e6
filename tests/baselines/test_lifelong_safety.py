"""Lifelong planners never run a robot into another and never jam: random instances with
moving obstacles (Hypothesis), golden cases where a robot's plan fails or an obstacle stops a
robot, and the reference seeds that used to collide or stall."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrpp_bench
from mrpp_bench.baselines import make_policy
from mrpp_bench.baselines.classical import OnlinePIBT, moving_obstacle_flags
from mrpp_bench.core.config import EnvConfig
from mrpp_bench.envs import MultiRobotGridEnv
from mrpp_bench.experiments.runner import run_episode
from tests.worlds import world_from_picture

PLANNERS = ["pibt", "windowed", "prioritized", "guided_pibt"]


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    robots=st.integers(2, 24),
    density=st.sampled_from([0.0, 0.15, 0.3]),
    moving=st.integers(0, 3),
    model=st.sampled_from(["random_walk", "bounce"]),
    method=st.sampled_from(PLANNERS),
)
def test_no_lifelong_planner_runs_a_robot_into_another(
    seed, robots, density, moving, model, method
):
    config = EnvConfig(
        height=9,
        width=11,
        map_kind="density",
        density=density,
        single_component=True,
        num_robots=robots,
        goal_mode="random",
        on_goal="next",
        num_moving=moving,
        moving_model=model,
        action_set="absolute",
        view="local",
        view_radius=2,
        reward="sparse",
        max_steps=40,
    )
    try:
        env = MultiRobotGridEnv(config)
        env.reset(seed=seed)
    except mrpp_bench.ConfigError:
        return  # the map cannot hold them
    result = run_episode(env, make_policy(method), seed=seed)
    assert result.episode.collisions_robot == 0, (method, seed)


def test_a_robot_stopped_by_an_obstacle_is_not_followed():
    # Robot 0 may step right next to the random-walk obstacle (risky: it may be stopped
    # there); robot 1 behind it must not follow into its cell.
    world = world_from_picture(
        """
        10.o
        ....
        """,
        {0: (0, 3), 1: (0, 2)},
        on_goal="next",
        moving_model="random_walk",
    )
    pibt = OnlinePIBT(world.obstacles, world.goals, world.positions, seed=0)
    blocked, risky = moving_obstacle_flags(world)
    assert risky[2] and blocked[3], "the obstacle's free neighbour is risky, its cell blocked"
    nxt = pibt.step(world.positions, blocked=blocked, risky=risky)
    if tuple(nxt[0]) == (0, 2):  # robot 0 stepped into the risky cell ...
        assert tuple(nxt[1]) != (0, 1), "... so nobody follows it"


def test_a_bouncing_obstacle_blocks_exactly_its_next_cell():
    # Heading right (3): it enters (0, 1) next; nothing else is blocked or risky.
    world = world_from_picture("o..\n0..", {0: (0, 2)}, moving_dirs=(3,), on_goal="next")
    blocked, risky = moving_obstacle_flags(world)
    assert blocked.reshape(2, 3).tolist() == [[True, True, False], [False, False, False]]
    assert not risky.any()


def test_a_robot_kept_waiting_off_its_goal_comes_to_step_aside():
    # Robot 1 stays put on the way of robot 0. Staying (3 from the goal) beats stepping down
    # (4) for plain PIBT, which waits for ever; a robot kept waiting comes to step aside and
    # goes round.
    world = world_from_picture(
        """
        01..
        ....
        """,
        {0: (0, 3), 1: (0, 1)},
        on_goal="next",
    )
    pibt = OnlinePIBT(world.obstacles, world.goals, world.positions, seed=0)
    frozen = np.array([False, True])
    cells = world.positions
    path = []
    for _ in range(12):
        cells = pibt.step(cells, frozen=frozen)
        path.append(tuple(cells[0]))
    assert tuple(cells[1]) == (0, 1), "a frozen robot never moves"
    assert path[: OnlinePIBT.PATIENCE] == [(0, 0)] * OnlinePIBT.PATIENCE, "it waits first"
    assert (0, 3) in path, "then goes round"
    plain = OnlinePIBT(world.obstacles, world.goals, world.positions, seed=0)
    plain.PATIENCE = 10**9  # no stay cost: plain PIBT
    cells = world.positions
    for _ in range(12):
        cells = plain.step(cells, frozen=frozen)
    assert tuple(cells[0]) == (0, 0), "plain PIBT waits for ever"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env_id", "method", "seed"),
    [
        ("mrpp/LifelongRandom-32x32-128r-v0", "windowed", 1),
        ("mrpp/LifelongRooms-33x33-128r-v0", "windowed", 1),
        ("mrpp/LifelongRandomMoving-32x32-128r-v0", "windowed", 1),
        ("mrpp/LifelongRandomMoving-32x32-128r-v0", "pibt", 1),
        ("mrpp/LifelongRandomMoving-32x32-128r-v0", "pibt", 2),
        ("mrpp/LifelongRandom-32x32-64r-v0", "pibt", 1),
    ],
)
def test_the_reported_seeds_neither_collide_nor_stall(env_id, method, seed):
    env = mrpp_bench.make(env_id)
    result = run_episode(env, make_policy(method), seed=seed)
    assert result.episode.collisions_robot == 0
    arrivals = np.zeros(result.trace.length, dtype=np.int64)
    for robot in result.trace.robots.values():
        goals = robot.goal_cells
        for t in range(1, len(goals)):
            arrivals[t - 1] += goals[t] != goals[t - 1]
    window = np.convolve(arrivals, np.ones(100, dtype=np.int64), mode="valid")
    assert window.min() > 0, "throughput fell to zero for 100 steps"


def test_a_lifelong_windowed_episode_with_moving_obstacles_has_no_robot_collision():
    env = mrpp_bench.make("mrpp/LifelongRandomMoving-32x32-16r-v0", max_steps=120)
    result = run_episode(env, make_policy("windowed"), seed=1)
    assert result.episode.collisions_robot == 0
    assert result.episode.goals_per_robot > 2


def test_guide_paths_keep_opposite_flows_apart():
    # Two routes between the ends of the top row: the top row itself (7 steps) and round the
    # bottom (11). Robot 0 goes right along the top; robot 1, going left, is guided round the
    # bottom rather than head-on into robot 0's flow.
    from mrpp_bench.baselines.classical import GuidedPIBT

    obstacles = np.array(
        [[c == "#" for c in row] for row in ("........", ".######.", "........")], dtype=bool
    )
    starts = np.array([[0, 0], [0, 7]])
    goals = np.array([[0, 7], [0, 0]])
    guided = GuidedPIBT(obstacles, goals, starts, seed=0)
    rows_0 = {int(c) // 8 for c in guided.paths[0]}
    rows_1 = {int(c) // 8 for c in guided.paths[1]}
    assert rows_0 == {0}, "the first robot's guide is its shortest path"
    assert 2 in rows_1, "the second goes round the other way"
    # Its table follows the guide: from its start, stepping down (the guide) beats stepping
    # left along the top (against the flow).
    table = guided.dist[1]
    assert table[1 * 8 + 7] < table[0 * 8 + 6]
    # A robot's path leaves the flow counts when it gets its next goal.
    before = guided.edge_use.sum()
    guided.set_goals(np.array([[0, 7], [2, 0]]), cells=np.array([[0, 1], [0, 7]]))
    assert guided.edge_use.sum() != before and guided.tables_built == 3


def test_guided_pibt_plays_lifelong_ids_without_collisions_and_refuses_others():
    env = mrpp_bench.make("mrpp/LifelongRandomMoving-32x32-16r-v0", max_steps=80)
    result = run_episode(env, make_policy("guided_pibt"), seed=3)
    assert result.episode.collisions_robot == 0 and result.episode.goals_per_robot > 2
    with pytest.raises(ValueError, match="use pibt"):
        run_episode(mrpp_bench.make("mrpp/Random-16x16-4r-v0"), make_policy("guided_pibt"), 0)
