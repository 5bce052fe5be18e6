"""The hard-family generators: one connected free component, seeding, layout, `.map` export."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrpp_bench
from mrpp_bench.core.config import ConfigError, EnvConfig
from mrpp_bench.core.maps import (
    keep_largest_component,
    load_movingai_map,
    maze_map,
    random_density_map,
    rooms_map,
    save_movingai_map,
    to_movingai,
    warehouse_endpoints,
    warehouse_map,
)
from mrpp_bench.core.search import connected_components
from mrpp_bench.envs.presets import HARD_FAMILIES


def components(obstacles: np.ndarray) -> int:
    return connected_components(obstacles)[1]


def adjacent_free_pairs(obstacles: np.ndarray) -> int:
    free = ~obstacles
    return int((free[1:] & free[:-1]).sum() + (free[:, 1:] & free[:, :-1]).sum())


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    height=st.integers(5, 40),
    width=st.integers(5, 40),
    corridor=st.integers(1, 3),
    wall=st.integers(1, 2),
)
def test_maze_is_one_tree_of_corridors(seed, height, width, corridor, wall):
    try:
        grid = maze_map(np.random.default_rng(seed), height, width, corridor, wall)
    except ValueError:
        assert ((height - wall) // (corridor + wall)) * ((width - wall) // (corridor + wall)) < 2
        return
    assert grid.shape == (height, width)
    assert components(grid.obstacles) == 1
    # The border is wall, so robots never leave through the edge of the map.
    assert grid.obstacles[0].all() and grid.obstacles[:, 0].all()
    if corridor == 1:
        # A perfect maze: a tree, so free cells - 1 == adjacent free pairs.
        assert adjacent_free_pairs(grid.obstacles) == (~grid.obstacles).sum() - 1
    again = maze_map(np.random.default_rng(seed), height, width, corridor, wall)
    assert again == grid


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    height=st.integers(5, 40),
    width=st.integers(5, 40),
    room=st.integers(2, 8),
    door=st.integers(1, 3),
)
def test_rooms_are_connected_through_doors_of_the_given_width(seed, height, width, room, door):
    door = min(door, room)
    try:
        grid = rooms_map(np.random.default_rng(seed), height, width, room, door)
    except ValueError:
        assert ((height - 1) // (room + 1)) * ((width - 1) // (room + 1)) < 2
        return
    assert components(grid.obstacles) == 1
    rows, cols = (height - 1) // (room + 1), (width - 1) // (room + 1)
    # Every shared wall has one door of exactly door_width cells.
    wall_col = room + 1
    opening = ~grid.obstacles[1 : 1 + room, wall_col]
    if cols > 1:
        assert opening.sum() == door
        assert np.ptp(np.flatnonzero(opening)) == door - 1
    free = (~grid.obstacles).sum()
    assert free == rows * cols * room * room + door * (rows * (cols - 1) + cols * (rows - 1))
    assert rooms_map(np.random.default_rng(seed), height, width, room, door) == grid


@settings(max_examples=30, deadline=None)
@given(
    height=st.integers(4, 40),
    width=st.integers(12, 70),
    length=st.integers(1, 8),
    depth=st.integers(1, 3),
    aisle=st.integers(1, 2),
    band=st.integers(1, 5),
)
def test_warehouse_shelves_aisles_and_free_bands(height, width, length, depth, aisle, band):
    try:
        grid = warehouse_map(None, height, width, length, depth, aisle, band)
    except ValueError:
        return
    assert components(grid.obstacles) == 1
    bands = warehouse_endpoints(height, width, band)
    assert not grid.obstacles[bands].any()
    assert grid.obstacles.any()
    # Shelf blocks are depth x length rectangles: every blocked cell's block has that size.
    labels, count = connected_components(~grid.obstacles)
    for k in range(count):
        rows, cols = np.nonzero(labels == k)
        assert np.ptp(rows) + 1 == depth and np.ptp(cols) + 1 == length
        assert len(rows) == depth * length


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(4, 30), density=st.floats(0.0, 0.6))
def test_keep_largest_component_leaves_one(seed, size, density):
    grid = random_density_map(np.random.default_rng(seed), size, size + 3, density)
    kept = keep_largest_component(grid)
    labels, _ = connected_components(grid.obstacles)
    if (~grid.obstacles).sum() == 0:
        return
    assert components(kept.obstacles) == 1
    sizes = np.bincount(labels[labels >= 0])
    assert (~kept.obstacles).sum() == sizes.max()
    assert not (kept.obstacles < grid.obstacles).any()  # it only blocks, never frees


@pytest.mark.parametrize("family", HARD_FAMILIES, ids=lambda f: f.name)
def test_hard_family_resets_hold_one_component_and_are_seeded(family):
    env_id = f"mrpp/{family.name}-{family.config.height}x{family.config.width}-"
    env_id += f"{family.robots[-1]}r-v0"
    env = mrpp_bench.make(env_id)
    for seed in range(3):
        _, infos = env.reset(seed=seed)
        obstacles = env.state()[0] > 0
        assert components(obstacles) == 1
        starts = [info["cell"] for info in infos.values()]
        goals = [info["goal"] for info in infos.values()]
        assert len(set(starts)) == len(starts) == family.robots[-1]
        assert len(set(goals)) == len(goals)
        assert not any(obstacles[c] for c in starts + goals)
        if family.config.map_kind == "warehouse":
            bands = warehouse_endpoints(*obstacles.shape, family.config.band_width)
            assert all(bands[c] for c in starts + goals)
        _, again = env.reset(seed=seed)
        assert [i["goal"] for i in again.values()] == goals
        assert np.array_equal(env.state()[0] > 0, obstacles)


def test_the_largest_hard_counts_fill_about_a_quarter_of_the_free_cells():
    for family in HARD_FAMILIES:
        env = mrpp_bench.make(
            f"mrpp/{family.name}-{family.config.height}x{family.config.width}-"
            f"{family.robots[-1]}r-v0"
        )
        env.reset(seed=0)
        free = int((env.state()[0] == 0).sum())
        # The warehouse's robots share its side bands (44% of them at 256), the rest the map.
        assert 0.12 <= family.robots[-1] / free <= 0.3, family.name
    assert max(max(f.robots) for f in HARD_FAMILIES) >= 256


def test_movingai_export_round_trips(tmp_path):
    grid = rooms_map(np.random.default_rng(3), 17, 26, 4, 2)
    path = save_movingai_map(grid, tmp_path / "rooms.map")
    assert load_movingai_map(path) == grid
    assert to_movingai(grid).splitlines()[:4] == ["type octile", "height 17", "width 26", "map"]
    env = mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(path), num_robots=6)
    env.reset(seed=0)
    assert np.array_equal(env.state()[0] > 0, grid.obstacles)


def test_generator_fields_are_checked_and_only_read_by_their_generator():
    with pytest.raises(ConfigError, match="corridor_width must be a positive integer"):
        EnvConfig(map_kind="maze", corridor_width=0)
    with pytest.raises(ConfigError, match="door_width=5 is wider than room_size=4"):
        EnvConfig(map_kind="rooms", room_size=4, door_width=5)
    with pytest.raises(ConfigError, match="only read with map_kind='warehouse'"):
        EnvConfig(map_kind="maze").replace(band_width=3)
    with pytest.raises(ConfigError, match="single_component must be True or False"):
        EnvConfig(map_kind="density", single_component=1)
    with pytest.raises(ConfigError, match="map_kind='maze': a 4x4 maze"):
        mrpp_bench.make("mrpp/Maze-31x31-32r-v0", height=4, width=4, num_robots=1).reset(seed=0)


def test_configs_of_earlier_versions_keep_their_hashes():
    # The new generator fields are left out of to_json at their defaults, so a results file
    # written by 0.3 still matches the config this version resolves.
    config = mrpp_bench.make("mrpp/Random-32x32-16r-v0").config
    assert "band_width" not in config.to_json()
    changed = config.replace(map_kind="warehouse", band_width=3)
    assert '"band_width":3' in changed.to_json()
    import json
    from pathlib import Path

    manifest = Path(__file__).parents[2] / "experiments/results/paper_static_paper/manifest.json"
    recorded = json.loads(manifest.read_text())["envs"][0]
    assert mrpp_bench.make(recorded["id"]).config.config_hash() == recorded["config_hash"]
