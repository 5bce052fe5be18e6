from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.baselines import DStarLite, astar
from tests.reference import dijkstra_length


def reference(obstacles, start, goal, connectivity):
    if connectivity == 4:
        return dijkstra_length(obstacles, start, goal, 1, None)
    return dijkstra_length(obstacles, start, goal, 10, 14)


@settings(max_examples=120, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    connectivity=st.sampled_from([4, 8]),
    height=st.integers(2, 12),
    width=st.integers(2, 12),
)
def test_cost_equals_dijkstra_after_every_change(seed, connectivity, height, width):
    """Cells toggle along the walk; after each change D* Lite agrees with a fresh Dijkstra."""
    rng = np.random.default_rng(seed)
    world = rng.random((height, width)) < 0.25
    free = np.argwhere(~world)
    if len(free) < 2:
        return
    cell = tuple(free[rng.integers(len(free))].tolist())
    goal = tuple(free[rng.integers(len(free))].tolist())
    planner = DStarLite(world, cell, goal, connectivity)
    assert planner.plan() == reference(world, cell, goal, connectivity)
    for _ in range(12):
        changes = []
        for _ in range(int(rng.integers(1, 4))):
            toggled = (int(rng.integers(height)), int(rng.integers(width)))
            if toggled in (cell, goal):
                continue
            world[toggled] = not world[toggled]
            changes.append((toggled, bool(world[toggled])))
        planner.update_cells(changes)
        cost = planner.plan()
        assert cost == reference(world, cell, goal, connectivity)
        path = planner.path()
        if math.isfinite(cost):
            assert tuple(path[0]) == cell and tuple(path[-1]) == goal
            assert not world[path[:, 0], path[:, 1]].any()
        if len(path) > 1:
            cell = tuple(path[1].tolist())
            planner.move_to(cell)


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    connectivity=st.sampled_from([4, 8]),
    height=st.integers(2, 20),
    width=st.integers(2, 20),
    use_sync=st.booleans(),
)
def test_cost_equals_dijkstra_under_heavy_change_and_moves_off_the_path(
    seed, connectivity, height, width, use_sync
):
    """Up to 5 changes a step and ~30 moves, some along the path, some to a random free
    neighbour or cell off it, some with no change at all: the cost is Dijkstra's every time and
    a finite cost always comes with a path (``km`` must grow with every move of the start)."""
    rng = np.random.default_rng(seed)
    world = rng.random((height, width)) < rng.uniform(0.0, 0.35)
    free = np.argwhere(~world)
    if len(free) < 2:
        return
    cell = tuple(free[rng.integers(len(free))].tolist())
    goal = tuple(free[rng.integers(len(free))].tolist())
    planner = DStarLite(world, cell, goal, connectivity)
    assert planner.plan() == reference(world, cell, goal, connectivity)
    for _ in range(30):
        # Move: along the path, to a free neighbour, or jump to any free cell.
        path = planner.path()
        how = rng.integers(3)
        if how == 0 and len(path) > 1:
            cell = tuple(path[1].tolist())
        else:
            if how == 1:
                r, c = cell
                near = world[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
                options = np.argwhere(~near) + np.array([max(r - 1, 0), max(c - 1, 0)])
            else:
                options = np.argwhere(~world)
            cell = tuple(options[rng.integers(len(options))].tolist())
        planner.move_to(cell)
        # Change 0-5 cells (never the robot's nor the goal's).
        changes = []
        for _ in range(int(rng.integers(0, 6))):
            toggled = (int(rng.integers(height)), int(rng.integers(width)))
            if toggled in (cell, goal):
                continue
            world[toggled] = not world[toggled]
            changes.append((toggled, bool(world[toggled])))
        if use_sync:
            planner.sync(world)
        else:
            planner.update_cells(changes)
        cost = planner.plan()
        assert cost == reference(world, cell, goal, connectivity)
        path = planner.path()
        assert math.isfinite(cost) == (len(path) > 0)
        if len(path):
            assert tuple(path[0]) == cell and tuple(path[-1]) == goal
            assert not world[path[:, 0], path[:, 1]].any()


def test_sync_rejects_a_map_of_another_shape():
    planner = DStarLite(np.zeros((3, 4), dtype=bool), (0, 0), (2, 3))
    with pytest.raises(ValueError, match="shape"):
        planner.sync(np.zeros((4, 3), dtype=bool))


def test_repair_after_one_blocked_cell_is_cheap_when_the_length_holds():
    obstacles = np.zeros((32, 32), dtype=bool)
    planner = DStarLite(obstacles, (31, 0), (0, 31))
    assert planner.plan() == 62
    path = [tuple(p) for p in planner.path().tolist()]
    before = planner.expansions
    blocked = path[len(path) // 2]
    planner.update_cells([(blocked, True)])
    assert planner.plan() == 62  # an open grid has many equally short detours
    repair = planner.expansions - before
    obstacles[blocked] = True
    scratch = astar(obstacles, (31, 0), (0, 31)).expansions
    assert repair * 5 <= scratch, (repair, scratch)
    assert blocked not in {tuple(p) for p in planner.path().tolist()}


def test_counters_and_searched_cells():
    obstacles = np.zeros((6, 9), dtype=bool)
    planner = DStarLite(obstacles, (5, 0), (0, 8))
    planner.plan()
    assert planner.expansions == len(planner.last_searched) > 0
    assert planner.key_updates == 0  # km is still 0: no key is ever out of date
    planner.move_to((4, 0))
    planner.update_cells([((3, 3), True)])
    planner.plan()
    assert planner.stats.computes == 2


def test_unreachable_goal_and_bad_cells():
    obstacles = np.zeros((3, 4), dtype=bool)
    obstacles[:, 2] = True
    planner = DStarLite(obstacles, (0, 0), (0, 3))
    assert math.isinf(planner.plan()) and len(planner.path()) == 0
    planner.update_cells([((1, 2), False)])
    assert planner.plan() == 5
    with pytest.raises(ValueError, match="outside"):
        DStarLite(obstacles, (5, 0), (0, 3))


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), connectivity=st.sampled_from([4, 8]))
def test_sync_leaves_the_search_as_update_cells_leaves_it(seed, connectivity):
    """``sync`` (one compiled pass over the map) against ``update_cells`` given the changed
    cells in index order: the same g, rhs, km and OPEN after every step, so the same plans,
    expansions and paths. A step with nothing changed leaves km alone until a change or plan
    (it grows by the whole move then, not by its parts)."""
    rng = np.random.default_rng(seed)
    height, width = int(rng.integers(3, 14)), int(rng.integers(3, 14))
    world = rng.random((height, width)) < 0.2
    free = np.argwhere(~world)
    if len(free) < 2:
        return
    cell = tuple(free[0].tolist())
    goal = tuple(free[-1].tolist())
    synced = DStarLite(world, cell, goal, connectivity)
    listed = DStarLite(world, cell, goal, connectivity)
    for _ in range(15):
        new = world.copy()
        if rng.random() < 0.7:  # else nothing changes this step
            flips = rng.random((height, width)) < 0.08
            new ^= flips
            new[cell] = new[goal] = False
        changed = [((r, c), bool(new[r, c])) for r, c in np.argwhere(new != world).tolist()]
        world = new
        assert synced.sync(world) == listed.update_cells(changed) == len(changed)
        for a, b in ((synced.g, listed.g), (synced.rhs, listed.rhs)):
            np.testing.assert_array_equal(a, b)
        assert (synced.km, synced.last, synced.size) == (listed.km, listed.last, listed.size)
        np.testing.assert_array_equal(
            synced._heap[:, : synced.size], listed._heap[:, : listed.size]
        )
        if rng.random() < 0.5:
            assert synced.plan() == listed.plan()
            assert synced.expansions == listed.expansions
            np.testing.assert_array_equal(synced.path(), listed.path())
            path = synced.path()
            if len(path) > 1:
                cell = tuple(path[1].tolist())
        else:  # a move with no plan: km must wait for the next change
            step = rng.integers(len(free))
            cell = tuple(free[step].tolist()) if not world[tuple(free[step])] else cell
        synced.move_to(cell)
        listed.move_to(cell)
