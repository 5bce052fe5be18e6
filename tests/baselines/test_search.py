from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.baselines import astar
from mrpp_bench.core import load_movingai_map, load_movingai_scen
from tests.reference import bfs_length, dijkstra_length


@st.composite
def grids(draw):
    height = draw(st.integers(1, 14))
    width = draw(st.integers(1, 14))
    seed = draw(st.integers(0, 2**32 - 1))
    density = draw(st.floats(0.0, 0.45))
    rng = np.random.default_rng(seed)
    obstacles = rng.random((height, width)) < density
    free = np.argwhere(~obstacles)
    if len(free) == 0:
        obstacles[0, 0] = False
        free = np.array([[0, 0]])
    start = tuple(free[rng.integers(len(free))].tolist())
    goal = tuple(free[rng.integers(len(free))].tolist())
    return obstacles, start, goal


def assert_valid_path(obstacles, result, start, goal, diagonal):
    path = result.path
    assert tuple(path[0]) == start and tuple(path[-1]) == goal
    assert not obstacles[path[:, 0], path[:, 1]].any()
    steps = np.abs(np.diff(path, axis=0))
    assert (steps.max(axis=1) == 1).all()
    if not diagonal:
        assert (steps.sum(axis=1) == 1).all()
    cost = sum(math.sqrt(2) if dr and dc else 1.0 for dr, dc in steps.tolist())
    assert cost == pytest.approx(result.cost)


@settings(max_examples=150, deadline=None)
@given(grids())
def test_astar_4_connected_equals_bfs(case):
    obstacles, start, goal = case
    result = astar(obstacles, start, goal, connectivity=4)
    assert result.cost == bfs_length(obstacles, start, goal)
    assert len(result.expanded) == result.expansions
    if result.found:
        assert_valid_path(obstacles, result, start, goal, diagonal=False)
        assert len(result.path) == result.cost + 1
        assert tuple(result.expanded[-1]) == goal


@settings(max_examples=150, deadline=None)
@given(grids())
def test_astar_8_connected_equals_octile_dijkstra(case):
    obstacles, start, goal = case
    result = astar(obstacles, start, goal, connectivity=8)
    want = dijkstra_length(obstacles, start, goal, 1.0, math.sqrt(2))
    assert result.cost == pytest.approx(want, abs=1e-9) or (math.isinf(want) and not result.found)
    if result.found:
        assert_valid_path(obstacles, result, start, goal, diagonal=True)


def test_open_grid_corner_to_corner_expands_only_the_path():
    result = astar(np.zeros((32, 32), dtype=bool), (31, 0), (0, 31))
    assert result.cost == 62
    assert result.expansions == 63  # larger-g ties: straight down the path


def test_expansions_are_deterministic_and_distinct_cells():
    rng = np.random.default_rng(5)
    obstacles = rng.random((40, 25)) < 0.3
    obstacles[39, 0] = obstacles[0, 24] = False
    a = astar(obstacles, (39, 0), (0, 24))
    b = astar(obstacles, (39, 0), (0, 24))
    assert np.array_equal(a.expanded, b.expanded) and np.array_equal(a.path, b.path)
    assert len({tuple(c) for c in a.expanded.tolist()}) == a.expansions


def test_no_path_and_bad_input():
    obstacles = np.zeros((3, 5), dtype=bool)
    obstacles[:, 2] = True
    result = astar(obstacles, (0, 0), (0, 4))
    assert not result.found and math.isinf(result.cost) and result.expansions == 6
    with pytest.raises(ValueError, match=r"start .* is an obstacle"):
        astar(obstacles, (1, 2), (0, 4))
    with pytest.raises(ValueError, match="outside the 3x5 map"):
        astar(obstacles, (0, 0), (3, 0))
    with pytest.raises(ValueError, match="connectivity"):
        astar(obstacles, (0, 0), (0, 1), connectivity=6)


def test_movingai_scen_optimal_lengths(movingai_files):
    map_path, scen_path = movingai_files
    obstacles = load_movingai_map(map_path).obstacles
    entries = load_movingai_scen(scen_path)
    assert entries
    for entry in entries:
        result = astar(obstacles, entry.start, entry.goal, connectivity=8)
        assert abs(result.cost - entry.optimal_length) < 1e-6
