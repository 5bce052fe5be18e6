"""Scenario sampling: a map, robot starts and goals, and moving obstacles.

Every robot can reach its goal on the static map. Generated maps are redrawn up to
``config.max_retries`` times; a fixed map (ASCII or MovingAI) that cannot hold the scenario fails at
once with a ``ConfigError`` saying why.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from mrpp_bench.core.config import ConfigError, EnvConfig
from mrpp_bench.core.maps import (
    GridMap,
    keep_largest_component,
    load_ascii_map,
    load_movingai_map,
    load_movingai_scen,
    maze_map,
    open_map,
    random_blocks_map,
    random_density_map,
    read_movingai_size,
    rooms_map,
    warehouse_endpoints,
    warehouse_map,
)
from mrpp_bench.core.search import bfs_distances, connected_components, pair_distances


@dataclass(frozen=True, eq=False)
class Scenario:
    """One episode's layout.

    Attributes:
        grid: The static map.
        starts: ``int64 (N, 2)`` robot start cells ``(row, col)``.
        goals: ``int64 (N, 2)`` goal cells.
        optimal_lengths: ``int64 (N,)`` 4-connected shortest path length L* from start to goal on
            the static map.
        moving_cells: ``int64 (M, 2)`` initial moving-obstacle cells.
        moving_dirs: ``int64 (M,)`` initial directions (0 up, 1 down, 2 left, 3 right).
    """

    grid: GridMap
    starts: np.ndarray
    goals: np.ndarray
    optimal_lengths: np.ndarray
    moving_cells: np.ndarray
    moving_dirs: np.ndarray


class _Unsatisfiable(Exception):
    """This map cannot hold the scenario; the message says why."""


def load_fixed_map(config: EnvConfig) -> GridMap | None:
    """The map of an ``ascii`` or ``movingai`` config (read once), else None.

    The env calls it first, so it also checks, before anything is allocated, that the robots
    and moving obstacles fit (``check_capacity``).

    Raises:
        ConfigError: if they cannot fit into the map's free cells.
    """
    grid = None
    if config.map_kind == "ascii":
        grid = load_ascii_map(config.map_text or "")
    elif config.map_kind == "movingai":
        _check_file(config.map_path or "", "map_path", ".map")
        grid = load_movingai_map(config.map_path or "")
    check_capacity(config, grid)
    return grid


def _check_file(path: str, field: str, kind: str) -> None:
    """Raise ``ConfigError`` naming ``field`` unless ``path`` is an existing file."""
    if os.path.isdir(path):
        raise ConfigError(f"{field} {path} is a folder, give a {kind} file")
    if not os.path.exists(path):
        raise ConfigError(
            f"{field} {path} does not exist: give the path of a MovingAI {kind} file "
            f"(a relative path is taken from the current folder, {os.getcwd()})"
        )


#: Generators whose maps all have the same number of free cells, whatever the seed (the
#: seed moves the maze's walls, the rooms' doors), so that one draw counts them.
FIXED_LAYOUTS = frozenset({"maze", "rooms", "warehouse", "open"})


def check_capacity(config: EnvConfig, grid: GridMap | None = None) -> None:
    """Fail at once if the scenario cannot fit: starts, goals and moving obstacles need cells.

    Args:
        config: The environment config.
        grid: The fixed map (its free cells count); None for a generated map: one of
            ``FIXED_LAYOUTS`` is drawn once and its free cells count, any other has at most
            ``height * width`` free cells.

    Raises:
        ConfigError: naming ``num_robots`` (and ``num_moving``) and the limit.
    """
    if grid is None and config.map_kind in FIXED_LAYOUTS:
        # Every map of these generators has the same number of free cells: count one.
        try:
            grid = generate_map(config, np.random.default_rng(0))
        except ConfigError:  # bad generator parameters: reset names them
            grid = None
        if grid is not None:
            free = int(grid.obstacles.size - np.count_nonzero(grid.obstacles))
            where = f"a {config.height}x{config.width} {config.map_kind} map"
            config.check_capacity(free, where)
            return
    if grid is None:
        where = f"a {config.height}x{config.width} map"
        config.check_capacity(config.height * config.width, where)
    else:
        free = int(grid.obstacles.size - np.count_nonzero(grid.obstacles))
        config.check_capacity(free, f"the {grid.height}x{grid.width} map {grid.name!r}")


def generate_map(config: EnvConfig, rng: np.random.Generator) -> GridMap:
    """Draw a map from the config's generator (``blocks``, ``density``, ``open``, ``maze``,
    ``warehouse`` or ``rooms``).

    Raises:
        ConfigError: if the generator's parameters do not fit the map size.
    """
    try:
        return _generate(config, rng)
    except ValueError as err:
        raise ConfigError(f"map_kind={config.map_kind!r}: {err}") from err


def _generate(config: EnvConfig, rng: np.random.Generator) -> GridMap:
    if config.map_kind == "maze":
        return maze_map(rng, config.height, config.width, config.corridor_width, config.wall_width)
    if config.map_kind == "rooms":
        return rooms_map(rng, config.height, config.width, config.room_size, config.door_width)
    if config.map_kind == "warehouse":
        return warehouse_map(
            rng,
            config.height,
            config.width,
            config.shelf_length,
            config.shelf_depth,
            config.aisle_width,
            config.band_width,
        )
    if config.map_kind == "blocks":
        return random_blocks_map(
            rng,
            config.height,
            config.width,
            config.min_blocks,
            config.max_blocks,
            config.min_block_size,
            config.max_block_size,
        )
    if config.map_kind == "density":
        grid = random_density_map(rng, config.height, config.width, config.density)
        return keep_largest_component(grid) if config.single_component else grid
    if config.map_kind == "open":
        return open_map(config.height, config.width)
    raise ConfigError(f"map_kind={config.map_kind!r} is a fixed map, not a generator")


MAP_STREAM = 0x6D6170  # "map": keeps map streams apart from reset-seed streams


def map_for_seed(config: EnvConfig, map_seed: int) -> GridMap:
    """The generated map of ``map_seed``: a function of the config and ``map_seed`` alone.

    Maps are drawn from the stream ``default_rng([MAP_STREAM, map_seed])`` until one can hold
    the scenario (checked with a probe draw from the same stream), so every run on this map
    seed, whatever its run seed, plays on the same map.

    Raises:
        ConfigError: if none of ``config.max_retries`` maps can hold the scenario.
    """
    rng = np.random.default_rng([MAP_STREAM, map_seed])
    last_reason = ""
    for _ in range(config.max_retries):
        grid = generate_map(config, rng)
        try:
            scenario = _sample_on(config, grid, rng, generated=True, scen=None)
        except _Unsatisfiable as why:
            last_reason = str(why)
            continue
        return scenario.grid  # with the study's goal corner cleared where needed
    raise ConfigError(
        f"cannot place the scenario on {config.max_retries} maps of map seed {map_seed}: "
        f"{last_reason}. Use fewer robots or moving obstacles, or a lower obstacle density"
    )


def sample_scenario(
    config: EnvConfig,
    rng: np.random.Generator,
    fixed_map: GridMap | None = None,
    scen_cells: tuple[np.ndarray, np.ndarray] | None = None,
) -> Scenario:
    """Sample a scenario in which every robot can reach its goal.

    Args:
        config: The environment config.
        rng: Source of all randomness for this scenario.
        fixed_map: The map to use instead of generating one (from ``load_fixed_map``, or
            ``map_for_seed`` for a generated map fixed by its map seed).
        scen_cells: Optional ``(starts, goals)`` arrays taken from a ``.scen`` file.

    Raises:
        ConfigError: if the config cannot be satisfied (more robots than free cells, a goal that
            is walled in, ...) within ``config.max_retries`` draws.
    """
    last_reason = ""
    tries = 1 if fixed_map is not None and scen_cells is not None else config.max_retries
    for _ in range(tries):
        grid = fixed_map if fixed_map is not None else generate_map(config, rng)
        try:
            return _sample_on(config, grid, rng, generated=fixed_map is None, scen=scen_cells)
        except _Unsatisfiable as why:
            if scen_cells is not None and fixed_map is not None:
                # Name the .scen entry the map blocks (that fix is another .scen file).
                _check_scen_cells(config, fixed_map, *scen_cells)
            last_reason = str(why)
    where = "the given map" if fixed_map is not None else f"{tries} generated maps"
    raise ConfigError(
        f"cannot place the scenario on {where}: {last_reason}. Use fewer robots or moving "
        "obstacles, a lower obstacle density, or another map"
    )


def _sample_on(
    config: EnvConfig,
    grid: GridMap,
    rng: np.random.Generator,
    generated: bool,
    scen: tuple[np.ndarray, np.ndarray] | None,
) -> Scenario:
    n = config.num_robots
    width = grid.width
    obstacles = grid.obstacles
    if scen is not None:
        starts, goals = scen
        optimal = _check_reachable(obstacles, starts, goals)
    elif config.goal_mode == "upper_right":
        goal = (0, width - 1)
        if obstacles[goal]:
            if not generated:
                raise _Unsatisfiable(f"the shared goal {goal} is an obstacle")
            # The study's goal corner is always free: clear it on generated maps.
            cleared = obstacles.copy()
            cleared[goal] = False
            grid = GridMap(cleared, name=grid.name)
            obstacles = grid.obstacles
        dist = bfs_distances(obstacles, goal)
        candidates = np.flatnonzero(dist.ravel() > 0)
        if candidates.size < n:
            raise _Unsatisfiable(
                f"only {candidates.size} free cells can reach the goal {goal}, need {n} starts"
            )
        flat = rng.choice(candidates, size=n, replace=False)
        starts = np.stack(np.divmod(flat, width), axis=1).astype(np.int64)
        goals = np.tile(np.array(goal, dtype=np.int64), (n, 1))
        optimal = dist.ravel()[flat].astype(np.int64)
    else:
        allowed = None
        if config.map_kind == "warehouse":
            allowed = warehouse_endpoints(grid.height, width, config.band_width)
        starts, goals = _sample_random_goals(obstacles, n, rng, allowed)
        optimal = _check_reachable(obstacles, starts, goals)

    moving_cells, moving_dirs = _sample_moving(config, obstacles, starts, goals, rng)
    return Scenario(grid, starts, goals, optimal, moving_cells, moving_dirs)


def _sample_random_goals(
    obstacles: np.ndarray, n: int, rng: np.random.Generator, allowed: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Distinct starts and distinct goals (each apart from its own start, in its component);
    with ``allowed`` (a boolean mask), starts and goals only on its cells."""
    width = obstacles.shape[1]
    labels, count = connected_components(obstacles)
    if allowed is not None:
        # Cells outside the mask neither start nor end a path, but robots pass through them:
        # components stay those of the whole map.
        labels = np.where(allowed, labels, -1)
    flat_labels = labels.ravel()
    sizes = np.bincount(flat_labels[flat_labels >= 0], minlength=max(count, 1))
    # A start needs at least one other cell in its component to hold its goal.
    usable = np.flatnonzero((flat_labels >= 0) & (sizes[np.maximum(flat_labels, 0)] >= 2))
    if usable.size < n:
        raise _Unsatisfiable(f"only {usable.size} free cells with room for a goal, need {n} starts")
    start_flat = rng.choice(usable, size=n, replace=False)
    # Cells grouped by component: a goal is a uniform pick from its start's group.
    by_label = np.argsort(flat_labels, kind="stable")
    first = np.searchsorted(flat_labels[by_label], np.arange(max(count, 1)))
    goal_flat = np.empty(n, dtype=np.int64)
    taken = np.zeros(obstacles.size, dtype=bool)
    for i, s in enumerate(start_flat.tolist()):
        label = flat_labels[s]
        lo, size = first[label], sizes[label]
        # Rejection sampling is exact for a uniform pick among the cells still allowed.
        for _ in range(16):
            cell = int(by_label[lo + rng.integers(size)])
            if cell != s and not taken[cell]:
                break
        else:
            group = by_label[lo : lo + size]
            group = group[(group != s) & ~taken[group]]
            if group.size == 0:
                raise _Unsatisfiable(
                    f"no free goal cell left in the component of robot_{i}'s start"
                )
            cell = int(group[rng.integers(group.size)])
        goal_flat[i] = cell
        taken[cell] = True
    starts = np.stack(np.divmod(start_flat, width), axis=1).astype(np.int64)
    goals = np.stack(np.divmod(goal_flat, width), axis=1).astype(np.int64)
    return starts, goals


def _check_scen_cells(
    config: EnvConfig, grid: GridMap, starts: np.ndarray, goals: np.ndarray
) -> None:
    """Raise ``ConfigError`` naming the ``.scen`` entry whose start or goal the map blocks."""
    obstacles = grid.obstacles
    height, width = obstacles.shape
    where = config.map_path or f"the {height}x{width} map"
    fix = "give the .scen file made for this map, or lower num_robots to use fewer entries"
    for i in range(len(starts)):
        for name, (r, c) in (("start", starts[i].tolist()), ("goal", goals[i].tolist())):
            if not (0 <= r < height and 0 <= c < width):
                raise ConfigError(
                    f"{config.scen_path}: entry {i + 1}'s {name} (x={c}, y={r}) is outside "
                    f"{where} ({width} wide, {height} high): {fix}"
                )
            if obstacles[r, c]:
                raise ConfigError(
                    f"{config.scen_path}: entry {i + 1}'s {name} (x={c}, y={r}) is blocked on "
                    f"{where}: {fix}"
                )
    optimal = pair_distances(obstacles, starts, goals)
    walled = np.flatnonzero(optimal < 0)
    if walled.size:
        i = int(walled[0])
        raise ConfigError(
            f"{config.scen_path}: entry {i + 1}'s goal cannot be reached from its start on "
            f"{where}: {fix}"
        )


def _check_reachable(obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    height, width = obstacles.shape
    for name, cells in (("start", starts), ("goal", goals)):
        for i, (r, c) in enumerate(cells.tolist()):
            if not (0 <= r < height and 0 <= c < width) or obstacles[r, c]:
                raise _Unsatisfiable(f"robot_{i}'s {name} {(r, c)} is outside the map or blocked")
    optimal = pair_distances(obstacles, starts, goals)
    walled = np.flatnonzero(optimal < 0)
    if walled.size:
        i = int(walled[0])
        raise _Unsatisfiable(
            f"robot_{i}'s goal {tuple(goals[i].tolist())} is walled off from its start"
        )
    return optimal


def _sample_moving(
    config: EnvConfig,
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    low, high = config.moving_range
    count = int(rng.integers(low, high + 1)) if high > 0 else 0
    if count == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64)
    width = obstacles.shape[1]
    free = ~obstacles.copy()
    free[starts[:, 0], starts[:, 1]] = False
    free[goals[:, 0], goals[:, 1]] = False
    candidates = np.flatnonzero(free.ravel())
    if candidates.size < count:
        raise _Unsatisfiable(f"only {candidates.size} free cells left for {count} moving obstacles")
    flat = rng.choice(candidates, size=count, replace=False)
    cells = np.stack(np.divmod(flat, width), axis=1).astype(np.int64)
    dirs = rng.integers(0, 4, size=count).astype(np.int64)
    return cells, dirs


def load_scen_cells(config: EnvConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """Starts and goals from the config's ``.scen`` file (``num_robots`` entries from
    ``scen_offset`` on).

    Raises:
        ConfigError: if the file's map size differs from ``map_path``'s, it has fewer than
            ``num_robots`` entries, or two of the chosen starts coincide.
    """
    if config.scen_path is None:
        return None
    _check_file(config.scen_path, "scen_path", ".scen")
    entries = load_movingai_scen(config.scen_path)
    if config.map_path is not None:
        _check_file(config.map_path, "map_path", ".map")
        height, width = read_movingai_size(config.map_path)
        for k, entry in enumerate(entries):
            if (entry.width, entry.height) != (width, height):
                raise ConfigError(
                    f"scen_path {config.scen_path}: entry {k + 1} is for a map of width "
                    f"{entry.width} and height {entry.height} ({entry.map_name}), but map_path "
                    f"{config.map_path} has width {width} and height {height}: give the .scen "
                    "file that belongs to this map"
                )
    first, count = config.scen_offset, config.num_robots
    if first >= len(entries):
        raise ConfigError(
            f"scen_offset={first} is past the last entry of {config.scen_path}, which has "
            f"{len(entries)} entries: use a scen_offset in 0..{len(entries) - 1}"
        )
    if len(entries) < first + count:
        offset = f" from scen_offset={first}" if first else ""
        raise ConfigError(
            f"{config.scen_path} has {len(entries)} entries but num_robots={count}{offset} "
            f"needs {first + count}: lower num_robots"
            + (" or scen_offset" if first else "")
            + ", or use a larger scenario file"
        )
    chosen = entries[first : first + count]
    starts = np.array([e.start for e in chosen], dtype=np.int64)
    goals = np.array([e.goal for e in chosen], dtype=np.int64)
    if len({tuple(s) for s in starts.tolist()}) < len(starts):
        raise ConfigError(
            f"{config.scen_path}: two starts of entries {first}..{first + count - 1} coincide "
            "(robots need distinct starts): use other entries (scen_offset, num_robots)"
        )
    return starts, goals


class GoalStreams:
    """The goals after the first of every robot, for ``on_goal="next"`` (lifelong).

    Robot ``i`` draws from its own generator (the ``i``-th child of ``seed``), uniformly among
    the cells where its first goal could lie (free cells of its start's connected component;
    on ``warehouse`` maps only those in the side bands), never the goal it just reached. The
    draws do not depend on where the robot or the others are, nor on when it arrives: every
    method meets the same goals in the same order on the same seed. A goal may be a cell
    another robot holds (it waits for it to leave).

    Args:
        config: The env config (its ``map_kind`` and ``band_width`` pick the cells).
        scenario: The episode (its map, starts and first goals).
        seed: The seed sequence of the streams.

    Raises:
        ConfigError: if a robot's component has no cell for a second goal.
    """

    def __init__(self, config: EnvConfig, scenario: Scenario, seed: np.random.SeedSequence) -> None:
        obstacles = scenario.grid.obstacles
        height, width = obstacles.shape
        self.width = width
        components, _ = connected_components(obstacles)
        labels = components
        if config.map_kind == "warehouse":
            labels = np.where(warehouse_endpoints(height, width, config.band_width), labels, -1)
        flat = labels.ravel()
        starts = np.asarray(scenario.starts, dtype=np.int64).reshape(-1, 2)
        start_labels = components[starts[:, 0], starts[:, 1]]
        self._pools: list[np.ndarray] = []
        by_label: dict[int, np.ndarray] = {}
        for i, label in enumerate(start_labels.tolist()):
            if label not in by_label:
                by_label[label] = np.flatnonzero(flat == label)
            pool = by_label[label]
            if pool.size < 2:
                raise ConfigError(
                    f"robot_{i}'s part of the map has {pool.size} cell(s) for goals, and "
                    "on_goal='next' needs two (consecutive goals differ): use a map whose free "
                    "cells are connected (single_component=True) or another on_goal"
                )
            self._pools.append(pool)
        self._rngs = [np.random.default_rng(child) for child in seed.spawn(len(starts))]

    def draw(self, robot: int, current: np.ndarray) -> tuple[int, int]:
        """Robot ``robot``'s next goal, a cell other than ``current`` (its goal just reached)."""
        pool = self._pools[robot]
        here = int(current[0]) * self.width + int(current[1])
        at = int(np.searchsorted(pool, here))
        if at < pool.size and pool[at] == here:
            k = int(self._rngs[robot].integers(pool.size - 1))
            k += k >= at  # skip the current goal: uniform over the others
        else:  # a first goal from a .scen file may lie outside the pool
            k = int(self._rngs[robot].integers(pool.size))
        return divmod(int(pool[k]), self.width)
