"""Build worlds from ASCII pictures for golden rule tests.

Picture characters: `.` free, `#` wall, `0`-`9` robots (robot i at digit i), `o` a moving obstacle
(in reading order; its initial direction comes from ``moving_dirs``).
"""

from __future__ import annotations

import numpy as np

from mrpp_bench.core.config import EnvConfig
from mrpp_bench.core.maps import GridMap
from mrpp_bench.core.scenario import Scenario
from mrpp_bench.core.search import bfs_distances
from mrpp_bench.core.world import World

UP, DOWN, LEFT, RIGHT, STAY = 0, 1, 2, 3, -1


def world_from_picture(
    picture: str,
    goals: dict[int, tuple[int, int]],
    moving_dirs: tuple[int, ...] = (),
    seed: int = 0,
    **config: object,
) -> World:
    rows = [line.strip() for line in picture.strip().splitlines()]
    obstacles = np.array([[ch == "#" for ch in row] for row in rows], dtype=bool)
    robots: dict[int, tuple[int, int]] = {}
    moving: list[tuple[int, int]] = []
    for r, row in enumerate(rows):
        for c, ch in enumerate(row):
            if ch.isdigit():
                robots[int(ch)] = (r, c)
            elif ch == "o":
                moving.append((r, c))
    n = len(robots)
    starts = np.array([robots[i] for i in range(n)], dtype=np.int64).reshape(-1, 2)
    goal_arr = np.array([goals[i] for i in range(n)], dtype=np.int64).reshape(-1, 2)
    return world_from_arrays(obstacles, starts, goal_arr, moving, moving_dirs, seed, **config)


def world_from_arrays(
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    moving_cells=(),
    moving_dirs: tuple[int, ...] = (),
    seed: int = 0,
    **config: object,
) -> World:
    """A world of ``obstacles`` with robots at ``starts`` bound for ``goals`` (and moving
    obstacles at ``moving_cells``) under the rules ``config`` sets."""
    obstacles = np.asarray(obstacles, dtype=bool)
    starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    moving = np.asarray(moving_cells, dtype=np.int64).reshape(-1, 2)
    optimal = np.array(
        [bfs_distances(obstacles, tuple(g))[tuple(s)] for s, g in zip(starts, goals, strict=True)],
        dtype=np.int64,
    )
    scenario = Scenario(
        grid=GridMap(obstacles),
        starts=starts,
        goals=goals,
        optimal_lengths=optimal,
        moving_cells=moving,
        moving_dirs=np.array(moving_dirs or (0,) * len(moving), dtype=np.int64),
    )
    settings = {"goal_mode": "random", **config}
    # The config only carries the rules here; the scenario above fixes the layout.
    cfg = EnvConfig(
        height=obstacles.shape[0],
        width=obstacles.shape[1],
        num_robots=max(len(starts), 1),
        **settings,
    )
    return World(cfg, scenario, np.random.default_rng(seed))


def picture_of(world: World) -> str:
    """The world drawn back as a picture (robots on the grid, moving obstacles)."""
    chars = np.where(world.obstacles, "#", ".").astype("<U1")
    for r, c in world.moving_positions:
        chars[r, c] = "o"
    for i in np.flatnonzero(world.on_grid):
        chars[world.positions[i, 0], world.positions[i, 1]] = str(i)
    return "\n".join("".join(row) for row in chars)


def dedent(picture: str) -> str:
    return "\n".join(line.strip() for line in picture.strip().splitlines())


def random_instance(
    seed: int, robots: int, height: int, width: int, density: float, spare: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """A random map (each cell a wall with probability ``density``) with distinct start and
    goal cells for ``robots`` robots and ``spare`` more distinct free cells: ``(obstacles,
    starts, goals, spare_cells)``, or None where the map has too few free cells."""
    rng = np.random.default_rng(seed)
    obstacles = rng.random((height, width)) < density
    free = np.argwhere(~obstacles)
    if len(free) < 2 * robots + spare:
        return None
    picks = rng.choice(len(free), size=2 * robots + spare, replace=False)
    cells = free[picks]
    return obstacles, cells[:robots], cells[robots : 2 * robots], cells[2 * robots :]
