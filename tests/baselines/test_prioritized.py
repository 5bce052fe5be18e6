from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.baselines import prioritized_plan
from mrpp_bench.baselines.prioritized import Reservations, space_time_astar
from mrpp_bench.core import load_ascii_map
from mrpp_bench.core.search import bfs_distances
from tests.baselines import prioritized_python
from tests.worlds import random_instance


def conflicts(paths, remove_on_goal=True):
    """Vertex and swap conflicts of timed paths; a removed robot leaves after its last step."""
    horizon = max((len(p) for p in paths), default=0)
    found = []
    for t in range(horizon):
        where = {}
        for i, path in enumerate(paths):
            if t >= len(path):
                if remove_on_goal:
                    continue
                cell = path[-1]
            else:
                cell = path[t]
            if cell in where:
                found.append(("vertex", t, where[cell], i))
            where[cell] = i
    for i, a in enumerate(paths):
        for j, b in enumerate(paths[:i]):
            for t in range(min(len(a), len(b)) - 1):
                if a[t] == b[t + 1] and a[t + 1] == b[t] and a[t] != a[t + 1]:
                    found.append(("swap", t, j, i))
    return found


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    robots=st.integers(1, 6),
    height=st.integers(4, 10),
    width=st.integers(4, 12),
    density=st.sampled_from([0.0, 0.1, 0.2]),
    remove_on_goal=st.booleans(),
    heuristic=st.sampled_from(["manhattan", "distance"]),
)
def test_plans_are_conflict_free_and_valid(
    seed, robots, height, width, density, remove_on_goal, heuristic
):
    """Removal or robots that stay on their goals (which then block it for good), with either
    heuristic: no vertex or swap conflicts, valid moves."""
    instance = random_instance(seed, robots, height, width, density)
    if instance is None:
        return
    obstacles, starts, goals, _ = instance
    result = prioritized_plan(
        obstacles, starts, goals, remove_on_goal=remove_on_goal, horizon=100, heuristic=heuristic
    )
    paths = [[tuple(c) for c in plan.path.tolist()] for plan in result.plans if plan.found]
    assert not conflicts(paths, remove_on_goal=remove_on_goal)
    for plan, start, goal in zip(result.plans, starts.tolist(), goals.tolist(), strict=True):
        if plan.found:
            assert list(plan.path[0]) == start and list(plan.path[-1]) == goal
            steps = np.abs(np.diff(plan.path, axis=0)).sum(axis=1)
            assert (steps <= 1).all()
            assert not obstacles[plan.path[:, 0], plan.path[:, 1]].any()
            # Arriving ends a robot's episode: it never passes its goal before the end.
            assert (plan.path[:-1] != goal).any(axis=1).all()
    # The first robot plans around nobody but the robots that wait for good (those that found
    # no plan): it fails only if those and the walls cut its goal off.
    failed = [k for k, plan in enumerate(result.plans) if not plan.found and k != 0]
    walls = obstacles.copy()
    walls[starts[failed, 0], starts[failed, 1]] = True
    walled_off = bfs_distances(walls, tuple(goals[0]))[tuple(starts[0])] < 0
    if not result.plans[0].found:
        assert walled_off
    if bfs_distances(obstacles, tuple(goals[0]))[tuple(starts[0])] < 0:
        assert not result.plans[0].found
    # Robots that found no plan wait on their starts: no plan passes through one.
    waiting = {tuple(starts[k]) for k, plan in enumerate(result.plans) if not plan.found}
    assert not any(cell in waiting for path in paths for cell in path)
    # Prioritized planning is incomplete in crowds, but two robots on an open map always
    # succeed: the second can always step aside from the first one's single path.
    if density == 0.0 and robots <= 2:
        assert result.success


def test_corridor_swap_is_solved_with_a_siding():
    # robot_1 steps into the siding above its start while robot_0 passes.
    grid = load_ascii_map(
        """
        ####.
        .....
        """
    )
    starts = np.array([[1, 0], [1, 4]])
    goals = np.array([[1, 4], [1, 0]])
    result = prioritized_plan(grid.obstacles, starts, goals)
    assert result.success
    paths = [[tuple(c) for c in p.path.tolist()] for p in result.plans]
    assert not conflicts(paths)


def test_unsolvable_instance_fails_within_its_budget():
    grid = load_ascii_map(".....")  # a corridor without a siding: the two cannot pass
    starts = np.array([[0, 0], [0, 4]])
    goals = np.array([[0, 4], [0, 0]])
    result = prioritized_plan(
        grid.obstacles, starts, goals, remove_on_goal=False, horizon=60, max_expansions=5000
    )
    assert not result.success
    assert result.plans[1].expansions <= 5000


def test_stay_mode_reserves_the_goal_after_arrival():
    grid = load_ascii_map(
        """
        ......
        ......
        """
    )
    # robot_0 finishes on (0, 2), which robot_1's straight path along row 0 would cross.
    starts = np.array([[0, 1], [0, 0]])
    goals = np.array([[0, 2], [0, 5]])
    result = prioritized_plan(grid.obstacles, starts, goals, remove_on_goal=False)
    assert result.success
    paths = [[tuple(c) for c in p.path.tolist()] for p in result.plans]
    assert not conflicts(paths, remove_on_goal=False)
    arrival = len(paths[0]) - 1
    assert all(cell != (0, 2) for cell in paths[1][arrival:])


def _same_plan(ours, theirs):
    np.testing.assert_array_equal(ours.path.reshape(-1, 2), theirs.path.reshape(-1, 2))
    assert ours.expansions == theirs.expansions
    np.testing.assert_array_equal(ours.expanded.reshape(-1, 2), theirs.expanded.reshape(-1, 2))


def _random_walk(rng, obstacles, cell, steps):
    path = [cell]
    for _ in range(steps):
        r, c = path[-1]
        dr, dc = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)][rng.integers(5)]
        nxt = (r + dr, c + dc)
        inside = 0 <= nxt[0] < obstacles.shape[0] and 0 <= nxt[1] < obstacles.shape[1]
        path.append(nxt if inside and not obstacles[nxt] else (r, c))
    return path


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    others=st.integers(0, 8),
    height=st.integers(2, 14),
    width=st.integers(2, 14),
    density=st.sampled_from([0.0, 0.15, 0.3]),
    stays=st.booleans(),
    heuristic=st.sampled_from(["manhattan", "distance"]),
    horizon=st.sampled_from([3, 20, 130]),
    max_expansions=st.sampled_from([1, 50, 5000]),
    window=st.sampled_from([None, 0, 3, 8]),
    planned=st.booleans(),
)
def test_compiled_search_matches_the_python_one(
    seed, others, height, width, density, stays, heuristic, horizon, max_expansions, window, planned
):
    """The compiled space-time A* gives exactly the path, expansion count and expanded cells
    (in order) of the pure-Python search it replaced (``prioritized_python``), under the same
    reservations: other robots' paths (planned ones, or random walks that cross and swap, some
    over 64 steps so the table's time axis grows), goals held for good, cells held forever from
    a time, held-clear cells, with windows, robots that stay and budgets that run out."""
    rng = np.random.default_rng(seed)
    obstacles = rng.random((height, width)) < density
    free = [tuple(cell) for cell in np.argwhere(~obstacles).tolist()]
    if len(free) < 2 * others + 2:
        return
    picks = rng.choice(len(free), size=2 * others + 2, replace=False)
    cells = [free[k] for k in picks]
    start, goal = cells[0], cells[1]
    ours, theirs = Reservations(obstacles.shape), prioritized_python.Reservations()
    if planned and others:
        starts, goals = np.array(cells[2::2]), np.array(cells[3::2])
        result = prioritized_plan(obstacles, starts, goals, remove_on_goal=not stays)
        paths = [[tuple(c) for c in plan.path.tolist()] for plan in result.plans if plan.found]
    else:
        paths = [
            _random_walk(rng, obstacles, cell, int(rng.integers(0, 90))) for cell in cells[2::2]
        ]
    for path in paths:
        held = stays and bool(rng.integers(2))
        ours.add_path(path, held)
        theirs.add_path(path, held)
    for cell in cells[3::2][: int(rng.integers(0, 3))]:
        since = int(rng.integers(0, 10))
        ours.forever[cell] = since
        theirs.forever[cell] = since
    transient = {cell: int(rng.integers(1, 4)) for cell in free[:2] if cell != start}
    ours.add_transient(transient)
    theirs.add_transient(transient)
    kwargs = dict(
        stays_at_goal=stays,
        horizon=horizon,
        max_expansions=max_expansions,
        heuristic=heuristic,
        window=window,
    )
    _same_plan(
        space_time_astar(obstacles, start, goal, ours, **kwargs),
        prioritized_python.space_time_astar(obstacles, start, goal, theirs, **kwargs),
    )


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    robots=st.integers(1, 10),
    height=st.integers(2, 12),
    width=st.integers(2, 12),
    density=st.sampled_from([0.0, 0.2]),
    remove_on_goal=st.booleans(),
    heuristic=st.sampled_from(["manhattan", "distance"]),
    window=st.sampled_from([None, 4]),
)
def test_prioritized_plans_match_the_python_search(
    seed, robots, height, width, density, remove_on_goal, heuristic, window
):
    """Whole prioritized plans (rounds, robots that wait, held-clear cells) with the compiled
    search equal those made with the Python one."""
    instance = random_instance(seed, robots, height, width, density, spare=1)
    if instance is None:
        return
    obstacles, starts, goals, spare = instance
    kwargs = dict(
        remove_on_goal=remove_on_goal,
        horizon=40,
        max_expansions=3000,
        transient={tuple(spare[0]): 2},
        heuristic=heuristic,
        window=window,
    )
    ours = prioritized_plan(obstacles, starts, goals, **kwargs)
    with prioritized_python.python_search():
        theirs = prioritized_plan(obstacles, starts, goals, **kwargs)
    for mine, old in zip(ours.plans, theirs.plans, strict=True):
        _same_plan(mine, old)


def test_a_map_too_large_for_the_search_keys_is_refused():
    obstacles = np.zeros((2, 2), dtype=bool)
    with pytest.raises(ValueError, match=r"too large.*max_steps"):
        space_time_astar(obstacles, (0, 0), (1, 1), Reservations((2, 2)), False, 2**60, 10)
