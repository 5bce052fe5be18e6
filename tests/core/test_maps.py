from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrpp_bench
from mrpp_bench.core import (
    MapFormatError,
    load_ascii_map,
    load_movingai_map,
    load_movingai_scen,
    random_blocks_map,
    random_density_map,
)
from mrpp_bench.core.config import ConfigError
from mrpp_bench.core.maps import read_movingai_size
from mrpp_bench.core.search import UNREACHABLE, bfs_distances, connected_components, pair_distances


def test_ascii_map_non_square():
    grid = load_ascii_map(
        """
        ..#.
        @...
        ....
        .#..
        ..##
        """
    )
    assert grid.shape == (5, 4)
    assert grid.obstacles[0, 2] and grid.obstacles[1, 0] and grid.obstacles[4, 3]
    assert not grid.obstacles[0, 0]
    assert grid.to_ascii().splitlines()[1] == "#..."
    assert not grid.obstacles.flags.writeable


def test_ascii_map_errors_name_the_line():
    with pytest.raises(MapFormatError, match="line 2, column 3"):
        load_ascii_map("...\n..x\n...")
    with pytest.raises(MapFormatError, match="line 3 has 2 cells"):
        load_ascii_map("...\n...\n..")
    with pytest.raises(MapFormatError, match="empty"):
        load_ascii_map("\n\n")


def test_movingai_map_and_scen(movingai_files):
    map_path, scen_path = movingai_files
    grid = load_movingai_map(map_path)
    assert grid.shape == (6, 9)
    assert grid.obstacles[1, 2] and grid.obstacles[2, 6] and grid.obstacles[4, 1]
    assert not grid.obstacles[3, 5]  # 'G' is passable
    entries = load_movingai_scen(scen_path)
    assert len(entries) == 5
    # x is the column, y the row: "8 0 0 5" is start (0, 8), goal (5, 0).
    assert entries[1].start == (0, 8) and entries[1].goal == (5, 0)
    assert entries[2].optimal_length == pytest.approx(6.41421356)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", r"small.map:6: map row has 2 cells"),
        ("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n", r"small.map:6, column 2"),
        ("type octile\nheight 3\nwidth 3\nmap\n...\n", r"height 3 but only 1 map rows"),
        ("type octile\nheight two\nwidth 3\nmap\n...\n", r"positive integer 'height'"),
        ("type octile\nsize 3\nmap\n", r"small.map:2: unexpected header"),
        ("type octile\nheight 1\nwidth 3\n", r"no 'map' line"),
    ],
)
def test_malformed_movingai_map(tmp_path, text, match):
    path = tmp_path / "small.map"
    path.write_text(text)
    with pytest.raises(MapFormatError, match=match):
        load_movingai_map(path)


#: The first bytes of a gzip file: not UTF-8 text.
BINARY = b"\x1f\x8b\x08\x00\xff\xfe binary \x00\x9c"


@pytest.mark.parametrize(
    ("name", "load", "match"),
    [
        ("room.map", load_movingai_map, r"room\.map: not a text MovingAI map file"),
        ("room.map.scen", load_movingai_scen, r"room\.map\.scen: not a text MovingAI scenario"),
        ("room.map", read_movingai_size, r"room\.map: not a text MovingAI map file"),
    ],
)
def test_a_binary_file_is_named_and_said_not_to_be_text(tmp_path, name, load, match):
    path = tmp_path / name
    path.write_bytes(BINARY)
    with pytest.raises(MapFormatError, match=match):
        load(path)


def test_binary_map_through_make_names_the_file(tmp_path):
    path = tmp_path / "room.map"
    path.write_bytes(BINARY)
    with pytest.raises(MapFormatError, match=r"room\.map: not a text"):
        mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(path))


def test_movingai_size_reads_the_header_only(tmp_path, movingai_files):
    map_path, _ = movingai_files
    assert read_movingai_size(map_path) == (6, 9)
    truncated = tmp_path / "header.map"
    truncated.write_text("type octile\nheight 4\nwidth 7\nmap\n")
    assert read_movingai_size(truncated) == (4, 7)


def test_a_scen_for_a_map_of_another_size_is_rejected(tmp_path, movingai_files):
    map_path, scen_path = movingai_files
    other = tmp_path / "other.map.scen"
    other.write_text(scen_path.read_text().replace("\t9\t6\t", "\t9\t7\t"))
    with pytest.raises(ConfigError, match=r"other\.map\.scen: entry 1 is for a map of width 9 "):
        mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(map_path), scen_path=str(other))
    env = mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(map_path), scen_path=str(scen_path))
    env.reset(seed=0)


def test_malformed_scen_names_the_line(tmp_path):
    path = tmp_path / "a.scen"
    path.write_text("version 1\n0\ta.map\t9\t6\t0\t0\t8\t5\t10.6\n0\ta.map\t9\t6\t0\t0\n")
    with pytest.raises(MapFormatError, match=r"a\.scen:3: expected 9 fields"):
        load_movingai_scen(path)


def test_generators_are_seeded_and_respect_parameters():
    a = random_blocks_map(np.random.default_rng(1), 20, 30, 5, 5, 2, 2)
    b = random_blocks_map(np.random.default_rng(1), 20, 30, 5, 5, 2, 2)
    assert a == b and a.shape == (20, 30)
    assert 4 <= a.obstacles.sum() <= 20  # five 2x2 blocks, maybe overlapping
    d = random_density_map(np.random.default_rng(0), 100, 60, 0.3)
    assert d.shape == (100, 60) and abs(d.obstacles.mean() - 0.3) < 0.03


def test_bfs_and_components_on_a_non_square_map():
    grid = load_ascii_map(
        """
        ...#...
        .#.#.#.
        ...#...
        """
    )
    dist = bfs_distances(grid.obstacles, (0, 0))
    assert dist[2, 2] == 4 and dist[0, 2] == 2
    assert dist[0, 4] == UNREACHABLE and dist[0, 3] == UNREACHABLE
    labels, count = connected_components(grid.obstacles)
    assert count == 2
    assert labels[0, 0] == labels[2, 2] != labels[0, 6] == labels[2, 4]
    assert labels[0, 3] == -1


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    height=st.integers(1, 12),
    width=st.integers(1, 15),
    density=st.floats(0.0, 0.5),
)
def test_pair_distances_equal_bfs(seed, height, width, density):
    rng = np.random.default_rng(seed)
    obstacles = rng.random((height, width)) < density
    free = np.argwhere(~obstacles)
    if len(free) == 0:
        return
    starts = free[rng.integers(len(free), size=6)]
    goals = free[rng.integers(len(free), size=6)]
    got = pair_distances(obstacles, starts, goals)
    want = [
        bfs_distances(obstacles, tuple(g))[tuple(s)] for s, g in zip(starts, goals, strict=True)
    ]
    assert got.tolist() == [int(w) for w in want]
