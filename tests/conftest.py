from __future__ import annotations

from pathlib import Path

import pytest

# A non-square MovingAI map (6 rows x 9 columns) and a scenario for it; x is the column.
MOVINGAI_MAP = """type octile
height 6
width 9
map
.........
..@@@....
..@...T..
.....G...
.OO......
.........
"""
# Optimal lengths: 8-connected octile distances without corner cutting (checked by Dijkstra).
MOVINGAI_SCEN = (
    "version 1\n"
    "0\tsmall.map\t9\t6\t0\t0\t8\t5\t11.24264069\n"
    "0\tsmall.map\t9\t6\t8\t0\t0\t5\t11.24264069\n"
    "0\tsmall.map\t9\t6\t4\t0\t4\t5\t6.41421356\n"
    "0\tsmall.map\t9\t6\t0\t3\t8\t3\t8.00000000\n"
    "0\tsmall.map\t9\t6\t1\t2\t7\t4\t7.41421356\n"
)


@pytest.fixture
def movingai_files(tmp_path: Path) -> tuple[Path, Path]:
    map_path = tmp_path / "small.map"
    scen_path = tmp_path / "small.map.scen"
    map_path.write_text(MOVINGAI_MAP)
    scen_path.write_text(MOVINGAI_SCEN)
    return map_path, scen_path
