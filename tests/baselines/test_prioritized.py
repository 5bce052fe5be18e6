from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.baselines import prioritized_plan
from mrpp_bench.core import load_ascii_map
from mrpp_bench.core.search import bfs_distances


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
    rng = np.random.default_rng(seed)
    obstacles = rng.random((height, width)) < density
    free = np.argwhere(~obstacles)
    if len(free) < 2 * robots:
        return
    picks = rng.choice(len(free), size=2 * robots, replace=False)
    starts, goals = free[picks[:robots]], free[picks[robots:]]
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
