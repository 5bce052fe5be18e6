"""Solvers under classical MAPF (``on_goal="nothing"``): every plan re-validated by a checker
written here (vertex, swap, walls, moves, goals, sum of costs), completeness and optimality
against an exhaustive search, pymapf's plans played through the env unchanged."""

from __future__ import annotations

import heapq
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrpp_bench
from mrpp_bench.baselines import mapf as mapf_module
from mrpp_bench.baselines.classical import (
    lacam_classical,
    lacam_star_classical,
    pibt_classical,
)
from mrpp_bench.baselines.policies import make_policy
from tests.baselines.test_mapf import BAY, ascii_env, play
from tests.worlds import random_instance

MOVES = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))


def check_plan(obstacles, starts, goals, paths) -> int:
    """Raise AssertionError unless ``paths`` (T+1, N, 2) is a valid classical MAPF plan;
    return its sum of costs (each robot's last arrival after which it stays)."""
    paths = np.asarray(paths)
    height, width = obstacles.shape
    assert paths.ndim == 3 and paths.shape[1:] == (len(starts), 2)
    assert (paths[0] == starts).all(), "the plan starts elsewhere"
    assert (paths[-1] == goals).all(), "the plan ends off the goals"
    for t in range(1, len(paths)):
        before, after = [list(map(tuple, p.tolist())) for p in (paths[t - 1], paths[t])]
        for a, b in zip(before, after, strict=True):
            assert (b[0] - a[0], b[1] - a[1]) in MOVES, f"a jump at step {t}"
            assert 0 <= b[0] < height and 0 <= b[1] < width, f"off the map at step {t}"
            assert not obstacles[b], f"into a wall at step {t}"
        assert len(set(after)) == len(after), f"a vertex conflict at step {t}"
        where = {cell: i for i, cell in enumerate(before)}
        for i, cell in enumerate(after):
            j = where.get(cell)
            assert j is None or j == i or after[j] != before[i], f"a swap at step {t}"
    soc = 0
    for k in range(len(starts)):
        away = [t for t in range(len(paths)) if tuple(paths[t, k]) != tuple(goals[k])]
        soc += away[-1] + 1 if away else 0
    return soc


def optimum(obstacles, starts, goals):
    """The optimal classical sum of costs by exhaustive search (None: no plan), for tiny
    instances: Dijkstra over (cells, settled robots) with every joint move; a robot may
    settle (stay on its goal for good) whenever it stands on it, at time 0 included."""
    height, width = obstacles.shape
    n = len(starts)
    goal = tuple(map(tuple, goals.tolist()))

    def options(cell):
        out = []
        for dr, dc in MOVES:
            r, c = cell[0] + dr, cell[1] + dc
            if 0 <= r < height and 0 <= c < width and not obstacles[r, c]:
                out.append((r, c))
        return out

    start = tuple(map(tuple, starts.tolist()))
    first = [i for i in range(n) if start[i] == goal[i]]
    best, queue = {}, []
    for k in range(len(first) + 1):
        for chosen in itertools.combinations(first, k):
            state = (start, tuple(i in chosen for i in range(n)))
            best[state] = 0
            queue.append((0, state))
    heapq.heapify(queue)
    while queue:
        cost, (cells, settled) = heapq.heappop(queue)
        if cost > best[(cells, settled)]:
            continue
        if cells == goal:
            return cost
        step = sum(not s for s in settled)
        choices = [[cells[i]] if settled[i] else options(cells[i]) for i in range(n)]
        for nxt in itertools.product(*choices):
            if len(set(nxt)) < n or any(
                nxt[i] == cells[j] and nxt[j] == cells[i] for i in range(n) for j in range(i + 1, n)
            ):
                continue
            arriving = [i for i in range(n) if not settled[i] and nxt[i] == goal[i]]
            for k in range(len(arriving) + 1):
                for chosen in itertools.combinations(arriving, k):
                    state = (nxt, tuple(settled[i] or i in chosen for i in range(n)))
                    if cost + step < best.get(state, 1 << 30):
                        best[state] = cost + step
                        heapq.heappush(queue, (cost + step, state))
    return None


def tiny_instance(seed, robots):
    rng = np.random.default_rng(seed)
    height, width = int(rng.integers(2, 5)), int(rng.integers(2, 5))
    found = random_instance(seed, robots, height, width, 0.2)
    if found is None:
        return None
    obstacles, starts, goals, _ = found
    if rng.random() < 0.3:  # a robot that starts on its goal
        goals[0] = starts[0]
        if len(set(map(tuple, goals.tolist()))) < robots:
            return None
    return obstacles, starts, goals


def test_the_checker_catches_what_it_is_for():
    obstacles = np.zeros((1, 3), dtype=bool)
    starts, goals = np.array([[0, 0], [0, 2]]), np.array([[0, 1], [0, 2]])
    good = np.array([[[0, 0], [0, 2]], [[0, 1], [0, 2]]])
    assert check_plan(obstacles, starts, goals, good) == 1
    bad = {
        "a vertex conflict": np.array([[[0, 0], [0, 2]], [[0, 1], [0, 1]], [[0, 1], [0, 2]]]),
        "ends off the goals": np.array([[[0, 0], [0, 2]]]),
    }
    for what, paths in bad.items():
        with pytest.raises(AssertionError, match=what):
            check_plan(obstacles, starts, goals, paths)
    with pytest.raises(AssertionError, match="a jump"):
        check_plan(obstacles, starts[:1], np.array([[0, 2]]), np.array([[[0, 0]], [[0, 2]]]))
    swap = np.array([[[0, 0], [0, 1]], [[0, 1], [0, 0]]])
    with pytest.raises(AssertionError, match="a swap"):
        check_plan(obstacles, np.array([[0, 0], [0, 1]]), np.array([[0, 1], [0, 0]]), swap)
    walls = np.array([[False, True, False]])
    with pytest.raises(AssertionError, match="wall"):
        check_plan(walls, starts, goals, good)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), robots=st.integers(2, 3))
def test_lacam_is_complete_and_lacam_star_optimal_on_tiny_instances(seed, robots):
    instance = tiny_instance(seed, robots)
    if instance is None:
        return
    obstacles, starts, goals = instance
    best = optimum(obstacles, starts, goals)
    plan = lacam_classical(obstacles, starts, goals, time_limit=60.0, seed=seed)
    star = lacam_star_classical(obstacles, starts, goals, max_iterations=10**6, time_limit=60.0)
    if best is None:
        assert not plan.solved and "no plan exists" in plan.reason, "it proves there is none"
        assert not star.solved
        return
    assert plan.solved, "a plan exists: complete LaCAM finds one"
    assert check_plan(obstacles, starts, goals, plan.paths) >= best
    assert star.solved and star.optimal
    assert check_plan(obstacles, starts, goals, star.paths) == best


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    robots=st.integers(1, 60),
    size=st.integers(4, 16),
    density=st.sampled_from([0.0, 0.1, 0.25]),
)
def test_lacam_and_pibt_plans_are_valid_wherever_they_are_found(seed, robots, size, density):
    found = random_instance(seed, robots, size, size + 3, density)
    if found is None:
        return
    obstacles, starts, goals, _ = found
    for plan in (
        lacam_classical(obstacles, starts, goals, time_limit=5.0, seed=seed),
        pibt_classical(obstacles, starts, goals, max_steps=200, seed=seed),
    ):
        if plan.solved:
            check_plan(obstacles, starts, goals, plan.paths)
        else:
            assert plan.paths.shape == (0, robots, 2) and plan.reason


def test_one_shot_pibt_passes_head_on_through_a_bay_with_the_swap_operation():
    obstacles = ~np.array([[c == "." for c in row] for row in BAY.strip().splitlines()])
    starts, goals = np.array([(1, 0), (1, 4)]), np.array([(1, 4), (1, 0)])
    plan = pibt_classical(obstacles, starts, goals, max_steps=50)
    assert plan.solved
    check_plan(obstacles, starts, goals, plan.paths)


def test_lacam_proves_a_head_on_swap_in_a_corridor_impossible():
    plan = lacam_classical(
        np.zeros((1, 3), dtype=bool), np.array([[0, 0], [0, 2]]), np.array([[0, 2], [0, 0]])
    )
    assert not plan.solved and "no plan exists" in plan.reason


def test_lacam_lets_a_robot_leave_its_goal_where_parking_would_fail():
    # Robot 0 starts on its goal in the corridor; robot 1 must pass through it to the left
    # end. Classically robot 0 ducks into the bay and comes back.
    obstacles = np.array([[True, True, False, True, True], [False] * 5])
    starts, goals = np.array([[1, 2], [1, 4]]), np.array([[1, 2], [1, 0]])
    plan = lacam_classical(obstacles, starts, goals)
    assert plan.solved
    check_plan(obstacles, starts, goals, plan.paths)
    assert (plan.paths[:, 0] != goals[0]).any(axis=1).any(), "robot 0 had to leave its goal"
    star = lacam_star_classical(obstacles, starts, goals)
    assert star.optimal and check_plan(obstacles, starts, goals, star.paths) == optimum(
        obstacles, starts, goals
    )


@pytest.mark.parametrize("method", ["lacam", "lacam_star", "cbs", "pymapf_lacam"])
def test_methods_solve_the_bay_swap_classically_without_collisions(method):
    env = ascii_env(BAY, [(1, 0), (1, 4)], [(1, 4), (1, 0)], on_goal="nothing")
    result = play(env, make_policy(method))
    episode = result.episode
    assert episode.success and episode.collisions_robot == 0
    if method in ("cbs", "lacam_star"):
        assert episode.sum_of_costs == 11  # the optimum, by the exhaustive search below
    assert (
        optimum(
            ~np.array([[c == "." for c in row] for row in BAY.strip().splitlines()]),
            np.array([(1, 0), (1, 4)]),
            np.array([(1, 4), (1, 0)]),
        )
        == 11
    )


@pytest.mark.parametrize("method", ["lacam", "lacam_star", "pibt", "pymapf_lacam", "cbs"])
def test_plans_play_through_a_classical_id_as_planned(method):
    env = mrpp_bench.make("mrpp/RoomsMAPF-33x33-64r-v1", num_robots=12)
    policy = make_policy(method)
    for seed in range(2):
        result = mapf_module_run(env, policy, seed)
        episode = result.episode
        assert episode.collisions_robot == 0 and episode.collisions_wall == 0
        assert episode.success
        if method != "pibt":
            # The env counts the cost as the solver does (last arrival, for good).
            assert episode.sum_of_costs == episode.solver_planned_soc


def mapf_module_run(env, policy, seed):
    from mrpp_bench.experiments.runner import run_episode

    return run_episode(env, policy, seed)


def test_pymapf_plans_that_pass_robots_over_their_goals_play_unchanged():
    # pymapf's LaCAM on a crowded open map: many robots cross their goals before settling.
    env = mrpp_bench.make(
        "mrpp/Random-16x16-4r-v0",
        map_kind="open",
        height=8,
        width=8,
        num_robots=40,
        on_goal="nothing",
        max_steps=200,
    )
    result = mapf_module_run(env, make_policy("pymapf_lacam"), 0)
    episode = result.episode
    assert episode.success and episode.collisions_robot == 0
    assert episode.replans == 0, "followed unchanged: never off its schedule"
    assert episode.sum_of_costs == episode.solver_planned_soc
    crossed = 0
    for robot in result.trace.robots.values():
        on = [cell == robot.goal for cell in robot.cells]
        crossed += any(a and not b for a, b in itertools.pairwise(on))
    assert crossed > 0, "the instance should make some robot leave its goal"


def test_online_pibt_builds_distance_tables_once_per_goal(monkeypatch):
    from mrpp_bench.baselines import classical

    calls = []
    real = classical._distances32

    def counting(nbr, goals):
        calls.append(len(goals))
        return real(nbr, goals)

    monkeypatch.setattr(classical, "_distances32", counting)
    monkeypatch.setattr(mapf_module, "distance_tables", None)  # the parking rule's: unused
    env = mrpp_bench.make("mrpp/RoomsMAPF-33x33-64r-v1", num_robots=30)
    policy = make_policy("pibt")
    result = mapf_module_run(env, policy, 0)
    assert result.episode.success
    assert calls == [30], "one table per goal, at reset, never per arrival"
    assert policy._online.tables_built == 30


def test_cbs_on_the_parking_rule_never_runs_into_a_parked_robot():
    # CBS plans robot 0 over its goal (1, 2) into the bay to let robot 1 pass; the parking
    # rule stops it on its goal at its first arrival. It must replan, not be run into.
    env = ascii_env(BAY, [(1, 1), (1, 4)], [(1, 2), (1, 0)], on_goal="stay")
    result = play(env, make_policy("cbs"))
    assert result.episode.collisions_robot == 0
    classical = play(
        ascii_env(BAY, [(1, 1), (1, 4)], [(1, 2), (1, 0)], on_goal="nothing"), make_policy("cbs")
    )
    assert classical.episode.success and classical.episode.collisions_robot == 0


def test_a_pymapf_solver_past_its_limit_is_stopped_and_lns_keeps_its_best_plan(monkeypatch):
    import time

    import pymapf

    def endless(problem, algorithm, observer=None, **options):
        # An anytime solver that reports a plan (straight to the goals) and never returns.
        if observer is not None:
            paths = {a.name: [a.start, a.goal] for a in problem.agents}
            observer(type("Event", (), {"payload": {"paths": paths}})())
        while True:
            time.sleep(0.01)

    monkeypatch.setattr(pymapf, "solve", endless)
    env = ascii_env("....", [(0, 0), (0, 2)], [(0, 1), (0, 3)], on_goal="nothing")
    lns = play(env, make_policy("lns", time_limit=0.2))
    assert lns.episode.solver_solved and lns.episode.success
    assert lns.episode.solver_planned_soc == 2
    cbs = play(env, make_policy("cbs", time_limit=0.2))
    assert cbs.episode.solver_solved is False, "stopped, recorded as a failure"
    assert not cbs.episode.success and cbs.episode.collisions_robot == 0


def test_random_restarts_rescue_a_search_an_unlucky_seed_sends_astray():
    # A Dense instance of the classical reference on which this seed's search went on for
    # 140 000 configurations without a plan before LaCAM2's random restart (RESTART_RATE).
    from mrpp_bench.experiments.sweep import policy_seed

    env = mrpp_bench.make("mrpp/DenseMAPF-32x32-160r-v1")
    _, infos = env.reset(seed=0, options={"map_seed": 3000020})
    obstacles = env.unwrapped.world.obstacles
    starts = np.array([infos[a]["cell"] for a in env.agents])
    goals = np.array([infos[a]["goal"] for a in env.agents])
    plan = lacam_classical(
        obstacles, starts, goals, max_iterations=20_000, seed=policy_seed(3000020, 0)
    )
    assert plan.solved
    check_plan(obstacles, starts, goals, plan.paths)
