"""MAPF solvers as methods: valid plans, CBS's optimum, recorded failures, finished robots,
refusals on moving maps, and the compiled PIBT step's invariants."""

from __future__ import annotations

import heapq
import itertools
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrpp_bench
from mrpp_bench.baselines.lacam import first_arrival_cost, lacam
from mrpp_bench.baselines.mapf import MAPF_POLICIES, CBSPolicy, LaCAMPolicy
from mrpp_bench.baselines.pibt import distance_tables, neighbour_table, pibt_step
from mrpp_bench.baselines.policies import make_policy
from mrpp_bench.core.maps import load_ascii_map
from mrpp_bench.experiments.runner import run_episode
from tests.worlds import random_instance

BAY = """
##.##
.....
"""
ROOMS = """
.....#.....
.....#.....
.....#.....
"""


def ascii_env(text: str, starts, goals, on_goal: str = "remove", **fields):
    """An env on an ASCII map; ``play`` gives it these starts and goals (as a .scen would)."""
    env = mrpp_bench.make(
        "mrpp/Random-16x16-4r-v0",
        map_kind="ascii",
        map_text=text,
        num_robots=len(starts),
        on_goal=on_goal,
        **fields,
    )
    env.fixed_cells = (np.array(starts), np.array(goals))
    return env


def play(env, policy, seed=0):
    """Play with the scenario's starts and goals replaced by the given ones."""
    starts, goals = env.fixed_cells
    unwrapped = env.unwrapped
    original = unwrapped._scen_cells
    unwrapped._scen_cells = (starts.astype(np.int64), goals.astype(np.int64))
    try:
        return run_episode(env, policy, seed)
    finally:
        unwrapped._scen_cells = original


def test_ascii_env_places_the_given_starts_and_goals():
    env = ascii_env(BAY, [(1, 0), (1, 4)], [(1, 4), (1, 0)])
    result = play(env, make_policy("cbs"))
    trace = result.trace.robots
    assert trace["robot_0"].start == (1, 0) and trace["robot_0"].goal == (1, 4)
    assert trace["robot_1"].start == (1, 4) and trace["robot_1"].goal == (1, 0)


def test_cbs_finds_the_optimum_of_a_head_on_swap_with_one_bay():
    # One robot must duck into the bay (2 extra moves) and the other wait one step for it:
    # 6 + 5 = 11 against a lower bound of 4 + 4.
    env = ascii_env(BAY, [(1, 0), (1, 4)], [(1, 4), (1, 0)])
    result = play(env, make_policy("cbs"))
    assert result.episode.success
    assert result.episode.sum_of_costs == 11
    assert result.episode.solver_planned_soc == 11
    assert result.episode.makespan == 6
    assert result.episode.collisions_robot == 0


def test_cbs_plans_robots_in_separate_rooms_on_their_shortest_paths():
    env = ascii_env(ROOMS, [(0, 0), (2, 10)], [(2, 4), (0, 6)])
    result = play(env, make_policy("cbs"))
    assert result.episode.sum_of_costs == 6 + 6
    assert result.episode.soc_over_lb == 1.0


@pytest.mark.parametrize("method", ["lacam", "pibt", "pymapf_lacam", "lns"])
def test_no_method_beats_the_optimum(method):
    env = ascii_env(BAY, [(1, 0), (1, 4)], [(1, 4), (1, 0)])
    result = play(env, make_policy(method))
    # PIBT alone is incomplete: on this tree it shuttles for ever (LaCAM's search fixes that).
    assert result.episode.success or method == "pibt"
    if result.episode.success:
        assert result.episode.sum_of_costs >= 11


def assert_valid_paths(paths: np.ndarray, obstacles: np.ndarray) -> None:
    """No vertex or swap conflict, one cell at most a step, never on an obstacle."""
    steps = np.abs(np.diff(paths, axis=0)).sum(axis=2)
    assert (steps <= 1).all()
    assert not obstacles[paths[..., 0], paths[..., 1]].any()
    for t in range(len(paths)):
        cells = [tuple(c) for c in paths[t].tolist()]
        assert len(set(cells)) == len(cells), f"vertex conflict at t={t}"
        if t:
            before = [tuple(c) for c in paths[t - 1].tolist()]
            moves = {(a, b) for a, b in zip(before, cells, strict=True) if a != b}
            assert not any((b, a) in moves for a, b in moves), f"swap at t={t}"


@pytest.mark.parametrize("env_id", ["mrpp/WarehouseMAPF-48x64-64r-v0", "mrpp/Dense-32x32-32r-v0"])
def test_lacam_plans_are_conflict_free_and_end_on_the_goals(env_id):
    env = mrpp_bench.make(env_id)
    remove = env.config.on_goal == "remove"
    for seed in range(2):
        _, infos = env.reset(seed=seed)
        obstacles = env.state()[0] > 0
        starts = np.array([i["cell"] for i in infos.values()])
        goals = np.array([i["goal"] for i in infos.values()])
        plan = lacam(obstacles, starts, goals, remove_on_goal=remove)
        assert plan.solved
        paths = plan.paths
        assert (paths[0] == starts).all() and (paths[-1] == goals).all()
        if not remove:
            assert_valid_paths(paths, obstacles)
            # A robot on its goal never moves again (the env ends its episode there).
            at = (paths == goals[None]).all(axis=2)
            first = at.argmax(axis=0)
            for k in range(len(goals)):
                assert at[first[k] :, k].all()
        else:
            # Arrived robots leave: check the robots still on the grid at each step.
            at = (paths == goals[None]).all(axis=2)
            arrived = np.maximum.accumulate(at, axis=0)
            for t in range(1, len(paths)):
                live = ~arrived[t - 1]
                assert_valid_paths(paths[t - 1 : t + 1, live], obstacles)


@pytest.mark.parametrize("method", ["lacam", "pibt", "cbs", "pymapf_pibt"])
def test_solver_episodes_have_no_robot_collision(method):
    env = mrpp_bench.make("mrpp/Random-16x16-4r-v0")
    for seed in range(3):
        result = run_episode(env, make_policy(method), seed)
        assert result.episode.success
        assert result.episode.collisions_robot == 0
        cells = [r.cells for r in result.trace.robots.values()]
        for path in cells:
            assert all(
                abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in itertools.pairwise(path)
            )


@pytest.mark.parametrize(
    "policy",
    [CBSPolicy(time_limit=0.0, max_expansions=0), LaCAMPolicy(max_iterations=1)],
    ids=["cbs", "lacam"],
)
def test_a_solver_out_of_budget_is_a_recorded_failure_and_its_robots_wait(policy):
    env = mrpp_bench.make("mrpp/Dense-32x32-32r-v0")
    result = run_episode(env, policy, 0)
    episode = result.episode
    assert episode.solver_solved is False
    assert not episode.success and episode.reached_fraction == 0.0
    assert episode.length == env.config.max_steps
    assert episode.solver_ms >= 0.0
    for robot in result.trace.robots.values():
        assert set(robot.cells) == {robot.start}  # they waited where they started


def test_finished_robots_of_a_mapf_id_stay_on_their_goals_as_obstacles():
    env = mrpp_bench.make("mrpp/DenseMAPF-32x32-32r-v0")
    assert env.config.on_goal == "stay"
    policy = make_policy("pibt")
    observations, infos = env.reset(seed=1)
    policy.reset(env, observations, infos, seed=1)
    finished: dict[str, tuple[int, int]] = {}
    latest = dict(infos)
    while env.agents:
        actions = policy.act(observations, latest)
        observations, _, terminations, _, step_infos = env.step(actions)
        latest.update(step_infos)
        for agent, done in terminations.items():
            if done and step_infos[agent]["reached"]:
                finished[agent] = step_infos[agent]["cell"]
        robots = env.state()[2] > 0
        for agent, cell in finished.items():
            assert robots[cell], f"{agent} left its goal {cell}"
            # Nobody else ever enters a finished robot's cell.
            assert all(latest[a]["cell"] != cell for a in env.agents)
    assert finished


@pytest.mark.parametrize("method", ["lacam", "cbs", "lns", "pymapf_lacam", "pymapf_pibt"])
def test_one_shot_solvers_refuse_moving_obstacles_and_name_what_applies(method):
    env = mrpp_bench.make("mrpp/DenseMoving-32x32-32r-v0")
    policy = MAPF_POLICIES[method]()
    reason = policy.applies_to(env.config)
    assert reason is not None and "pibt" in reason and "dstar_lite" in reason
    with pytest.raises(ValueError, match="cannot see moving obstacles"):
        run_episode(env, policy, 0)


def test_pibt_online_plays_moving_obstacles_without_touching_them():
    env = mrpp_bench.make("mrpp/DenseMoving-32x32-32r-v0")
    assert MAPF_POLICIES["pibt"].applies_to(env.config) is None
    for seed in range(2):
        episode = run_episode(env, make_policy("pibt"), seed).episode
        assert episode.collisions_obstacle == 0 and episode.collisions_robot == 0
        assert episode.reached_fraction > 0.5


def test_pibt_same_seed_same_episode():
    env = mrpp_bench.make("mrpp/Rooms-33x33-64r-v0")
    a = run_episode(env, make_policy("pibt"), 4)
    b = run_episode(env, make_policy("pibt"), 4)
    assert [r.cells for r in a.trace.robots.values()] == [r.cells for r in b.trace.robots.values()]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    height=st.integers(2, 9),
    width=st.integers(2, 9),
    density=st.floats(0.0, 0.4),
    share=st.floats(0.1, 0.9),
    forced=st.integers(0, 3),
)
def test_pibt_step_is_a_valid_joint_move(seed, height, width, density, share, forced):
    rng = np.random.default_rng(seed)
    obstacles = rng.random((height, width)) < density
    free = np.flatnonzero(~obstacles.ravel())
    n = int(len(free) * share)
    if n < 1:
        return
    now = rng.choice(free, size=n, replace=False).astype(np.int64)
    goals = rng.choice(free, size=n, replace=False)
    goal_cells = np.stack(np.divmod(goals, width), axis=1)
    dist = distance_tables(obstacles, goal_cells)
    nbr = neighbour_table(obstacles)
    blocked = obstacles.ravel() | (rng.random(height * width) < 0.1)
    tie = rng.random(height * width)
    who = rng.choice(n, size=min(forced, n), replace=False).astype(np.int64)
    where = np.array(
        [rng.choice([now[i], *[u for u in nbr[now[i]] if u >= 0]]) for i in who], dtype=np.int64
    )
    scratch = np.full(height * width, -1, dtype=np.int64)
    scratch2 = scratch.copy()
    order = rng.permutation(n).astype(np.int64)
    # A random robot must keep off a random neighbouring cell.
    avoid = np.full(n, -1, dtype=np.int64)
    shy = int(rng.integers(n))
    avoid[shy] = int(rng.choice([u for u in nbr[now[shy]].tolist() if u >= 0] or [-1]))
    nxt = pibt_step(
        now, order, np.arange(n), dist, nbr, blocked, tie, who, where, scratch, scratch2, avoid
    )
    assert (scratch == -1).all() and (scratch2 == -1).all()
    if nxt.size == 0:
        assert len(who) > 0  # only constraints can make a step impossible
        return
    assert len(set(nxt.tolist())) == n  # no vertex conflict
    position = {int(v): i for i, v in enumerate(now.tolist())}
    for i in range(n):
        here, there = int(now[i]), int(nxt[i])
        assert there == here or there in nbr[here].tolist()
        assert there == here or not blocked[there]
        j = position.get(there)
        assert j is None or j == i or int(nxt[j]) != here  # no swap
    for i, v in zip(who.tolist(), where.tolist(), strict=True):
        assert nxt[i] == v
    assert avoid[shy] < 0 or nxt[shy] != avoid[shy]


def test_pibt_pushes_a_lower_priority_robot_out_of_the_way():
    # robot 0 (high priority) needs the cell robot 1 sits on; robot 1 is on its goal but
    # moves aside into the free neighbour (priority inheritance).
    grid = load_ascii_map("...\n#.#")
    obstacles = grid.obstacles
    width = 3
    now = np.array([0 * width + 0, 0 * width + 1], dtype=np.int64)
    goals = np.array([(0, 2), (0, 1)])
    nxt = pibt_step(
        now,
        np.array([0, 1]),
        np.arange(2),
        distance_tables(obstacles, goals),
        neighbour_table(obstacles),
        obstacles.ravel().copy(),
        np.zeros(6),
        np.zeros(0, dtype=np.int64),
        np.zeros(0, dtype=np.int64),
        np.full(6, -1, dtype=np.int64),
        np.full(6, -1, dtype=np.int64),
        np.zeros(0, dtype=np.int64),
    )
    assert nxt.tolist() == [1, 1 * width + 1]


def test_prioritized_replans_around_robots_that_stay_on_their_goals():
    # A replan (after a moving obstacle, say) must treat finished robots as walls: before,
    # it planned through them, went off schedule at once and replanned every step.
    env = mrpp_bench.make(
        "mrpp/Random-16x16-4r-v0",
        map_kind="ascii",
        map_text=".....\n.....\n.....",
        num_robots=2,
        on_goal="stay",
    )
    policy = make_policy("prioritized")
    observations, infos = env.reset(seed=0)
    policy.reset(env, observations, infos)
    infos = {
        "robot_0": {**infos["robot_0"], "cell": (1, 2), "goal": (1, 2)},  # finished, stays
        "robot_1": {**infos["robot_1"], "cell": (1, 0), "goal": (1, 4)},
    }
    policy._plan(infos, ["robot_1"], env.state())
    path = policy._paths["robot_1"]
    assert path[0] == (1, 0) and path[-1] == (1, 4)
    assert (1, 2) not in path
    assert len(path) == 7  # around it: 4 + 2


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("lacam@max_iterations=-5", "max_iterations must be a whole number >= 0, got -5"),
        ("cbs@time_limit=abc", "time_limit must be a number of seconds >= 0, got 'abc'"),
        ("lns@iterations=2.5", "iterations must be a whole number >= 0, got 2.5"),
        ("lacam@max_iteration=3", "lacam takes max_iterations, time_limit"),
        ("lacam@3", "options are key=value pairs"),
        ("lacam@restarts=0", "restarts must be a whole number >= 1 (1: LaCAM), got 0"),
        ("lacam@restarts=2.5", "restarts must be a whole number >= 1 (1: LaCAM), got 2.5"),
        ("lacam_star@restarts=4", "drop it, or use lacam@restarts=4"),
        ("lacam@restart=4", "lacam has no option 'restart' (did you mean restarts?)"),
        ("pibt@shield=pibt", "pibt has no option 'shield' (a dqn: method's option)"),
    ],
)
def test_bad_solver_options_are_refused_at_load_naming_the_option(spec, message):
    from mrpp_bench.experiments.runner import load_method

    with pytest.raises(ValueError, match=re.escape(message)):
        load_method(spec)


def test_solver_options_reach_the_solver():
    from mrpp_bench.experiments.runner import load_method

    policy = load_method("lacam@max_iterations=1000,time_limit=2,restarts=4")
    assert (policy.max_iterations, policy.time_limit, policy.restarts) == (1000, 2.0, 4)
    assert load_method("cbs@time_limit=5").options["time_limit"] == 5.0


def _optimal_soc(obstacles, starts, goals, remove_on_goal):
    """The least sum of first-arrival times by Dijkstra over joint configurations, under the
    env's rules: distinct cells, no swaps (chains go through), a robot on its goal is done and
    leaves (``remove``) or walls its cell (``stay``). None if no plan exists."""
    height, width = obstacles.shape
    goals_t = tuple(map(tuple, goals.tolist()))
    start = tuple(map(tuple, starts.tolist()))
    best = {start: 0}
    heap = [(0, start)]
    while heap:
        cost, config = heapq.heappop(heap)
        if cost > best[config]:
            continue
        live = [k for k, cell in enumerate(config) if cell != goals_t[k]]
        if not live:
            return cost
        walls = (
            set() if remove_on_goal else {config[k] for k in range(len(config)) if k not in live}
        )
        choices = []
        for k in live:
            r, c = config[k]
            options = [
                (r + dr, c + dc)
                for dr, dc in ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))
                if 0 <= r + dr < height
                and 0 <= c + dc < width
                and not obstacles[r + dr, c + dc]
                and (r + dr, c + dc) not in walls
            ]
            choices.append(options)
        for move in itertools.product(*choices):
            if len(set(move)) < len(move):
                continue
            here = [config[k] for k in live]
            if any(
                move[a] == here[b] and move[b] == here[a]
                for a in range(len(live))
                for b in range(a)
            ):
                continue
            nxt = list(config)
            for k, cell in zip(live, move, strict=True):
                nxt[k] = cell
            nxt = tuple(nxt)
            if cost + len(live) < best.get(nxt, math.inf):
                best[nxt] = cost + len(live)
                heapq.heappush(heap, (cost + len(live), nxt))
    return None


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    robots=st.integers(1, 3),
    height=st.integers(2, 4),
    width=st.integers(2, 5),
    density=st.sampled_from([0.0, 0.2]),
    remove_on_goal=st.booleans(),
)
def test_lacam_star_finds_the_optimum_when_its_search_runs_out(
    seed, robots, height, width, density, remove_on_goal
):
    """LaCAM* on instances small enough to exhaust: its plan costs the optimum found by
    Dijkstra over joint configurations, it says the plan is optimal, and LaCAM's first plan
    never costs less."""
    instance = random_instance(seed, robots, height, width, density)
    if instance is None:
        return
    obstacles, starts, goals, _ = instance
    optimum = _optimal_soc(obstacles, starts, goals, remove_on_goal)
    star = lacam(obstacles, starts, goals, remove_on_goal, max_iterations=10**6, refine=True)
    first = lacam(obstacles, starts, goals, remove_on_goal, max_iterations=10**6)
    if optimum is None:
        assert not star.solved and not first.solved
        return
    assert star.solved and star.optimal
    if not remove_on_goal:
        assert_valid_paths(star.paths, obstacles)
    assert (star.paths[0] == starts).all() and (star.paths[-1] == goals).all()
    assert first_arrival_cost(star.paths, goals) == optimum
    if first.solved:
        assert first_arrival_cost(first.paths, goals) >= optimum and not first.optimal


def test_lacam_star_out_of_budget_returns_its_best_plan_not_proven():
    """Cut short after its first plan, LaCAM* returns a plan no worse than LaCAM's."""
    env = mrpp_bench.make("mrpp/Random-16x16-16r-v0")
    _, infos = env.reset(seed=3)
    obstacles = env.state()[0] > 0
    starts = np.array([i["cell"] for i in infos.values()])
    goals = np.array([i["goal"] for i in infos.values()])
    first = lacam(obstacles, starts, goals, True)
    star = lacam(obstacles, starts, goals, True, max_iterations=3000, refine=True)
    assert first.solved and star.solved and not star.optimal
    assert first_arrival_cost(star.paths, goals) <= first_arrival_cost(first.paths, goals)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    robots=st.integers(2, 6),
    size=st.integers(3, 6),
    remove_on_goal=st.booleans(),
)
def test_restarts_keep_the_cheapest_of_their_searches(seed, robots, size, remove_on_goal):
    """``restarts=k`` runs the searches of seeds ``seed, [seed, 1], ..`` and returns the
    cheapest plan, the earliest on a tie."""
    instance = random_instance(seed, robots, size, size + 1, 0.15)
    if instance is None:
        return
    obstacles, starts, goals, _ = instance
    k, budget = 5, 20_000
    alone = [
        lacam(
            obstacles,
            starts,
            goals,
            remove_on_goal,
            max_iterations=budget,
            seed=seed if j == 0 else [seed, j],
        )
        for j in range(k)
    ]
    together = lacam(
        obstacles, starts, goals, remove_on_goal, max_iterations=budget, seed=seed, restarts=k
    )
    if not alone[0].solved and "max_iterations" in alone[0].reason:
        # The first search spent the whole shared budget: the others never ran.
        assert not together.solved
        return
    solved = [p for p in alone if p.solved]
    assert together.solved == bool(solved)
    if not solved:
        return
    cheapest = min(
        solved, key=lambda p: first_arrival_cost(p.paths, goals)
    )  # min keeps the earliest
    assert np.array_equal(together.paths, cheapest.paths)
    if not remove_on_goal:
        assert_valid_paths(together.paths, obstacles)


def test_restarts_share_one_budget():
    """A search that spends the whole step budget leaves none to restart with: the same
    failure, after the same nodes, as one search."""
    env = mrpp_bench.make("mrpp/DenseMAPF-32x32-96r-v0")
    _, infos = env.reset(seed=0)
    obstacles = env.state()[0] > 0
    starts = np.array([i["cell"] for i in infos.values()])
    goals = np.array([i["goal"] for i in infos.values()])
    one = lacam(obstacles, starts, goals, False, max_iterations=300)
    many = lacam(obstacles, starts, goals, False, max_iterations=300, restarts=16)
    assert not one.solved and not many.solved
    assert many.nodes == one.nodes and many.reason == one.reason
    with pytest.raises(ValueError, match="restarts=0"):
        lacam(obstacles, starts, goals, False, restarts=0)


def _corridor_with_a_bay():
    """``....`` over ``#.##``: flat cells 0-3 the corridor, 5 the bay under cell 1."""
    obstacles = load_ascii_map("....\n#.##").obstacles
    scratch = np.empty(8, dtype=np.int64), np.empty(8, dtype=np.int64)
    return neighbour_table(obstacles), obstacles.ravel().copy(), scratch


def test_a_robot_keeps_off_its_goal_while_arriving_would_wall_another_in():
    """``on_goal="stay"``: robot a (cell 1) has its goal at cell 2, between robot b (cell 0)
    and b's goal (cell 3): a may not step onto it yet; b's goal walls nobody in."""
    from mrpp_bench.baselines.lacam import _walling_goals

    nbr, blocked, (label, queue) = _corridor_with_a_bay()
    goals = np.array([2, 3])
    avoid = _walling_goals(nbr, blocked, np.array([1, 0]), goals, label, queue)
    assert avoid.tolist() == [2, -1]
    assert not blocked[[1, 2, 3]].any()  # the check leaves the blocked cells as they were
    # Once b is in the bay... still cut off (the bay is on a's side); once b stands on a's
    # goal it moves on first, and a may follow.
    assert _walling_goals(nbr, blocked, np.array([1, 5]), goals, label, queue)[0] == 2
    assert _walling_goals(nbr, blocked, np.array([1, 2]), goals, label, queue)[0] == -1


def test_a_configuration_whose_parked_robots_wall_another_in_is_cut_off():
    from mrpp_bench.baselines.lacam import _cut_off

    nbr, blocked, (label, queue) = _corridor_with_a_bay()
    assert not _cut_off(nbr, blocked, np.array([0]), np.array([3]), label, queue)
    blocked[2] = True  # a robot parked on cell 2 for good
    assert _cut_off(nbr, blocked, np.array([0]), np.array([3]), label, queue)
    assert not _cut_off(nbr, blocked, np.array([5]), np.array([0]), label, queue)


@pytest.mark.parametrize(
    ("env_id", "seeds"),
    [
        ("mrpp/RoomsMAPF-33x33-64r-v0", range(8)),
        ("mrpp/MazeMAPF-31x31-32r-v0", (0, 1, 2, 3, 4, 6, 7)),
    ],
)
def test_lacam_solves_mapf_ids_where_robots_must_wait_to_arrive(env_id, seeds):
    """Under ``on_goal="stay"`` LaCAM keeps robots off goals that would wall others in, prunes
    configurations where parked robots already do, and steers around parked robots: it solves
    these instances within the method's default budget (LaCAM without those solved 1 in 16)."""
    env = mrpp_bench.make(env_id)
    for seed in seeds:
        _, infos = env.reset(seed=seed)
        obstacles = env.state()[0] > 0
        starts = np.array([i["cell"] for i in infos.values()])
        goals = np.array([i["goal"] for i in infos.values()])
        plan = lacam(obstacles, starts, goals, False, max_iterations=20_000)
        assert plan.solved, (env_id, seed, plan.reason)
        assert_valid_paths(plan.paths, obstacles)


def _reference_cost(cells: list, goal, on_goal: str) -> int:
    """One robot's cost, recomputed plainly from its cells (``cells[t]`` at time ``t``, the
    start first): under ``remove`` its first arrival, else the time from which it stays on its
    goal (one past the last time it is off it)."""
    cells = [tuple(cell) for cell in cells]
    goal = tuple(goal)
    if on_goal == "remove":
        return next(t for t, cell in enumerate(cells) if cell == goal)
    cost = 0
    for t, cell in enumerate(cells):
        if cell != goal:
            cost = t + 1
    return cost


@pytest.mark.parametrize("on_goal", ["remove", "stay", "nothing"])
@pytest.mark.parametrize("method", ["lacam", "lacam_star", "cbs", "lns", "pymapf_lacam"])
def test_the_planned_sum_of_costs_is_the_cost_of_the_plan_played(method, on_goal):
    """Each one-shot method reports its plan's sum of costs: on instances it follows without a
    replan that is the sum, recomputed here from the robots' cells, of each robot's cost."""
    for text, starts, goals in (
        (BAY, [(1, 0), (1, 4)], [(1, 4), (1, 0)]),
        (ROOMS, [(0, 0), (2, 10), (1, 2)], [(2, 4), (0, 6), (0, 2)]),
    ):
        result = play(ascii_env(text, starts, goals, on_goal=on_goal), make_policy(method))
        assert result.episode.success and result.episode.replans == 0
        robots = result.trace.robots.values()
        expected = sum(_reference_cost(r.cells, r.goal, on_goal) for r in robots)
        assert result.episode.solver_planned_soc == expected, text
        assert result.episode.sum_of_costs == expected, text
