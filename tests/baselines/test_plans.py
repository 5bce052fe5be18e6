"""``plan_error`` and ``sum_of_costs`` on hand-made plans: each kind of fault, where it is and
which robot it names (the MovingAI runner counts a plan solved only when ``plan_error`` passes
it)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mrpp_bench.baselines.plans import plan_error, sum_of_costs

OPEN = np.zeros((3, 4), dtype=bool)


def plan(*steps):
    return np.array(steps, dtype=np.int64)


def test_a_valid_plan_passes_and_costs_each_robot_its_last_arrival():
    # Robot 0 reaches (0, 1) at t=1, leaves at t=2, is back at t=3: cost 3. Robot 1 waits on
    # its goal throughout: cost 0. A chain where robot 0 follows robot 1 is fine.
    paths = plan(
        [[0, 0], [2, 3]],
        [[0, 1], [2, 3]],
        [[1, 1], [2, 3]],
        [[0, 1], [2, 3]],
    )
    assert plan_error(OPEN, paths[0], paths[-1], paths) is None
    assert sum_of_costs(paths, paths[-1]) == 3
    chain = plan([[0, 0], [0, 1]], [[0, 1], [0, 2]])
    assert plan_error(OPEN, chain[0], chain[-1], chain) is None


FAULTS = [
    # (paths, starts, goals, message): robot 1, not 0, is the one at fault where it can be.
    (plan([[0, 0], [1, 0]], [[0, 1], [1, 1]]), [[0, 0], [2, 2]], [[0, 1], [1, 1]],
     "robot 1 starts elsewhere"),
    (plan([[0, 0], [2, 0]], [[0, 1], [2, 1]]), [[0, 0], [2, 0]], [[0, 1], [2, 2]],
     "robot 1 ends off its goal"),
    # Off the top edge by a one-cell move (index -1 would wrap round in numpy), and the right.
    (plan([[0, 0], [2, 2]], [[-1, 0], [2, 3]], [[0, 0], [2, 3]]), None, None, "leaves the map"),
    (plan([[0, 3], [2, 2]], [[0, 4], [2, 3]], [[0, 3], [2, 3]]), None, None, "leaves the map"),
    (plan([[0, 0], [2, 0]], [[0, 1], [2, 1]], [[0, 2], [2, 3]]), None, None,
     "robot 1 jumps between t=1 and t=2"),
    (plan([[0, 0], [0, 3]], [[0, 1], [0, 2]], [[0, 1], [0, 1]], [[0, 1], [1, 1]]), None, None,
     "share a cell at t=2"),
    # A swap between t=2 and t=3, after steps where both moved and both waited.
    (plan([[1, 0], [1, 3]], [[1, 1], [1, 2]], [[1, 1], [1, 2]], [[1, 2], [1, 1]]), None, None,
     "swap cells between t=2 and t=3"),
    (np.zeros((0, 2, 2), dtype=np.int64), [[0, 0], [2, 3]], [[0, 0], [2, 3]],
     r"shape \(0, 2, 2\)"),
    (plan([[0, 0]]), [[0, 0], [2, 3]], [[0, 0], [2, 3]], r"shape \(1, 1, 2\)"),
]  # fmt: skip


@pytest.mark.parametrize(("paths", "starts", "goals", "message"), FAULTS)
def test_each_fault_is_named_where_it_is(paths, starts, goals, message):
    starts = paths[0] if starts is None else np.array(starts)
    goals = paths[-1] if goals is None else np.array(goals)
    error = plan_error(OPEN, starts, goals, paths)
    assert error is not None and re.search(message, error), error


def test_a_plan_into_an_obstacle_is_refused_at_its_time():
    walls = OPEN.copy()
    walls[1, 1] = True
    paths = plan([[0, 0], [2, 3]], [[0, 1], [2, 3]], [[1, 1], [2, 3]], [[0, 1], [2, 3]])
    assert plan_error(walls, paths[0], paths[-1], paths) == "robot 0 on an obstacle at t=2"


def test_a_swap_is_told_apart_from_a_rotation_and_from_two_robots_passing():
    # Two robots trading places in one step is a swap; four around a 2x2 block is a rotation.
    swap = plan([[0, 0], [0, 1]], [[0, 1], [0, 0]])
    assert "swap" in plan_error(OPEN, swap[0], swap[-1], swap)
    rotation = plan(
        [[0, 0], [0, 1], [1, 1], [1, 0]],
        [[0, 1], [1, 1], [1, 0], [0, 0]],
    )
    assert plan_error(OPEN, rotation[0], rotation[-1], rotation) is None
    # Moves elsewhere in the same step do not hide a swap.
    mixed = plan([[2, 0], [0, 0], [0, 1]], [[2, 1], [0, 1], [0, 0]])
    assert "swap" in plan_error(OPEN, mixed[0], mixed[-1], mixed)
    # On a wide map the (from, to) keys of two different moves must not collide.
    wide = np.zeros((2, 9), dtype=bool)
    passing = plan([[0, 0], [1, 8]], [[0, 1], [1, 7]])
    assert plan_error(wide, passing[0], passing[-1], passing) is None


def test_the_first_fault_is_named_when_several_robots_are_at_fault():
    # Robots 1 and 2 both end off their goals, robots 1 and 2 both jump: robot 1 is named.
    ends = plan([[0, 0], [1, 0], [2, 0]], [[0, 1], [1, 1], [2, 1]])
    goals = np.array([[0, 1], [1, 2], [2, 2]])
    assert "robot 1 ends off its goal" in plan_error(OPEN, ends[0], goals, ends)
    jumps = plan([[0, 0], [1, 0], [2, 0]], [[0, 1], [1, 2], [2, 2]])
    assert "robot 1 jumps" in plan_error(OPEN, jumps[0], jumps[-1], jumps)
    # Vertex conflicts at t=1 and t=2: the first is named.
    twice = plan([[0, 0], [0, 2]], [[0, 1], [0, 1]], [[0, 1], [0, 1]], [[0, 1], [0, 2]])
    assert "at t=1" in plan_error(OPEN, twice[0], twice[-1], twice)


def test_a_vertex_conflict_between_any_two_of_many_robots_is_found():
    # Three robots; the two that meet are the ones with the largest cells.
    paths = plan(
        [[0, 0], [2, 2], [2, 0]],
        [[0, 0], [2, 1], [2, 1]],
        [[0, 0], [2, 2], [2, 1]],
    )
    assert "share a cell at t=1" in plan_error(OPEN, paths[0], paths[-1], paths)


def test_swap_keys_do_not_collide_on_maps_of_any_shape():
    # On a 3x5 map a key built from a smaller base than the map's cell count would make
    # two unrelated moves look like a swap (or hide one).
    wide = np.zeros((3, 5), dtype=bool)
    moves = plan([[0, 0], [0, 4], [2, 0]], [[0, 1], [1, 4], [2, 1]])
    assert plan_error(wide, moves[0], moves[-1], moves) is None
    swap = plan([[2, 3], [2, 4]], [[2, 4], [2, 3]])
    assert "swap" in plan_error(wide, swap[0], swap[-1], swap)
