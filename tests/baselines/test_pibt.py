"""PIBT's priorities: the most urgent robot decides first, and a robot on its goal drops back to
its fractional priority (the shared helpers, ``OnlinePIBT`` and the ``pibt`` method)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.baselines.classical import OnlinePIBT
from mrpp_bench.baselines.pibt import initial_priorities, step_order, update_priorities
from mrpp_bench.baselines.policies import make_policy
from mrpp_bench.core.maps import load_ascii_map
from tests.baselines.test_mapf import ascii_env, play
from tests.worlds import random_instance

# A crossing: robot 0 goes left to right along the middle row, robot 1 top to bottom down the
# column; both need the centre cell first, and neither can step aside.
CROSSING = """
#.#
...
#.#
#.#
"""
CROSSING_STARTS = [(1, 0), (0, 1)]
CROSSING_GOALS = [(1, 2), (3, 1)]


def test_step_order_puts_the_most_urgent_robot_first_ties_by_index():
    order = step_order(np.array([0.5, 3.25, 1.0, 3.25, 0.0]))
    assert order.tolist() == [1, 3, 2, 0, 4]


def test_update_priorities_grows_robots_off_their_goals_and_resets_those_on_them():
    got = update_priorities(np.array([3.25, 2.5, 0.75, 7.0]), np.array([True, False, True, True]))
    assert got.tolist() == [0.25, 3.5, 0.75, 0.0]


def test_initial_priorities_rank_robots_farther_from_their_goals_higher():
    got = initial_priorities(np.array([2, 0, 3]))
    assert got.tolist() == pytest.approx([0.5, 0.0, 0.75])


@pytest.mark.parametrize("on_goal", ["remove", "stay", "nothing"])
def test_at_a_crossing_the_robot_farther_from_its_goal_goes_first(on_goal):
    """Robot 1 is 3 steps from its goal, robot 0 two: robot 1 starts with the higher priority,
    takes the centre, and robot 0 waits one step (both arrive at 3); the other way round robot
    0 would arrive at 2 and robot 1 at 4."""
    env = ascii_env(CROSSING, CROSSING_STARTS, CROSSING_GOALS, on_goal=on_goal)
    result = play(env, make_policy("pibt"))
    assert [robot.arrival for robot in result.robots] == [3, 3]


@pytest.mark.parametrize(("prio", "want"), [([5.0, 0.1], 0), ([0.1, 5.0], 1)])
def test_online_pibt_gives_the_crossing_to_the_higher_priority(prio, want):
    obstacles = load_ascii_map(CROSSING.strip()).obstacles
    online = OnlinePIBT(obstacles, np.array(CROSSING_GOALS), np.array(CROSSING_STARTS))
    online.prio[:] = prio
    nxt = online.step(np.array(CROSSING_STARTS))
    expected = [list(cell) for cell in CROSSING_STARTS]
    expected[want] = [1, 1]
    assert nxt.tolist() == expected


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 6), st.integers(3, 6), st.integers(3, 6))
def test_online_pibt_priorities_follow_pibts_rule(seed, robots, height, width):
    """Every step: +1 for a robot that ends off its goal, back to its fraction on it (a plain
    reference recomputed from the cells the step returns)."""
    instance = random_instance(seed, robots, height, width, 0.1)
    if instance is None:
        return
    obstacles, starts, goals, _ = instance
    online = OnlinePIBT(obstacles, goals, starts, seed=seed)
    cells = starts
    for _ in range(12):
        before = online.prio.copy()
        cells = online.step(cells)
        on_goal = (cells == goals).all(axis=1)
        expected = [
            p - np.floor(p) if here else p + 1.0
            for p, here in zip(before.tolist(), on_goal.tolist(), strict=True)
        ]
        assert online.prio.tolist() == pytest.approx(expected)
