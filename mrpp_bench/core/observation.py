"""Observation images: ``float32 (C, H, W)`` per robot, channels in a fixed order.

Channels: 0 static obstacles, 1 moving obstacles, 2 other robots, 3 self, 4 own goal, and with
relative actions 5 the cell ahead; with ``guidance="cost_to_go"`` four more (``GUIDANCE_CHANNELS``):
the free cells from which a step up, down, left or right brings the robot one step closer to its
own goal on the static map. ``global`` views show the whole map; ``local`` views a
``(2r+1, 2r+1)`` crop centred on the robot where outside-the-map reads as a static obstacle (and
as 0 in the guidance channels) and a goal outside the crop is drawn at the nearest cell of the
crop's border (as POGEMA does).
"""

from __future__ import annotations

import numba
import numpy as np

from mrpp_bench.core.world import DIRECTIONS, StackedWorlds, World

CHANNELS = ("static_obstacles", "moving_obstacles", "other_robots", "self", "goal", "ahead")
#: The channels ``guidance="cost_to_go"`` appends, after the others.
GUIDANCE_CHANNELS = ("closer_up", "closer_down", "closer_left", "closer_right")
STATE_CHANNELS = ("static_obstacles", "moving_obstacles", "robots", "goals")


class ObservationBuilder:
    """Builds the observations of many robots at once (one compiled loop).

    Args:
        view: ``global`` or ``local``.
        radius: Local view radius.
        with_ahead: Add the cell-ahead channel (relative actions).
        guidance: Add the four ``GUIDANCE_CHANNELS``.
    """

    def __init__(self, view: str, radius: int, with_ahead: bool, guidance: bool = False) -> None:
        self.local = view == "local"
        self.radius = radius
        self.base_channels = 6 if with_ahead else 5
        self.num_channels = self.base_channels + (len(GUIDANCE_CHANNELS) if guidance else 0)
        self.with_ahead = with_ahead
        self.guidance = guidance

    def shape(self, height: int, width: int) -> tuple[int, int, int]:
        """Observation shape for a map of ``height x width``."""
        if self.local:
            k = 2 * self.radius + 1
            return (self.num_channels, k, k)
        return (self.num_channels, height, width)

    def build(self, world: World, robots: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Observations of the robots with indices ``robots``: ``float32 (len, C, h, w)``.

        Args:
            world: The world to observe.
            robots: Robot indices.
            out: Optional array to write into instead (zeros on entry, C-contiguous, shape
                ``(len(robots), C, h, w)``, ``float32`` or ``uint8``, which batched envs keep):
                saves an allocation and a cast.
        """
        c, h, w = self.shape(world.height, world.width)
        if out is None:
            out = np.zeros((len(robots), c, h, w), dtype=np.float32)
        elif out.shape != (len(robots), c, h, w) or not out.flags.c_contiguous:
            raise ValueError(
                f"out must be a C-contiguous array of shape {(len(robots), c, h, w)}, "
                f"got shape {out.shape}"
            )
        _fill(
            world.obstacles,
            world.moving_grid,
            world.robot_grid,
            world.positions,
            world.goals,
            world.headings,
            np.ascontiguousarray(robots, dtype=np.int64),
            self.radius if self.local else -1,
            self.with_ahead,
            out,
        )
        if self.guidance:
            robots = np.ascontiguousarray(robots, dtype=np.int64)
            _fill_guidance(
                goal_distances(world, robots),
                world.positions,
                robots,
                np.arange(len(robots)),
                self.radius if self.local else -1,
                self.base_channels,
                out,
            )
        return out

    def build_stacked(self, stack: StackedWorlds, robots: np.ndarray, out: np.ndarray) -> None:
        """Observations of the ``robots`` (``bool (W, N)``) of every world of ``stack``,
        written over their rows of ``out`` (``(W, N, C, h, w)``, ``float32`` or ``uint8``;
        other rows are left as they are): what ``build`` gives world by world, in one call."""
        w, n = stack.num_worlds, stack.num_robots
        robots = np.ascontiguousarray(robots, dtype=np.bool_)
        if robots.shape != (w, n):  # the compiled loop does not check bounds
            raise ValueError(
                f"robots must be ({w}, {n}) for a stack of {w} worlds of {n} robots, got "
                f"{robots.shape}"
            )
        c, h, wd = self.shape(*stack.shape)
        if out.shape != (w, n, c, h, wd) or not out.flags.c_contiguous:
            raise ValueError(
                f"out must be a C-contiguous array of shape {(w, n, c, h, wd)}, got {out.shape}"
            )
        _fill_stacked(
            stack.obstacles,
            stack.moving_grid,
            stack.robot_grid,
            stack.positions,
            stack.goals,
            stack.headings,
            robots,
            self.radius if self.local else -1,
            self.with_ahead,
            out,
        )
        if self.guidance:
            # Into the chosen robots' own rows (``_fill_stacked`` has just zeroed them).
            for i in range(w):
                chosen = np.flatnonzero(robots[i])
                if len(chosen):
                    _fill_guidance(
                        goal_distances(stack.worlds[i], chosen),
                        stack.positions[i],
                        chosen,
                        chosen,
                        self.radius if self.local else -1,
                        self.base_channels,
                        out[i],
                    )


def goal_distances(world: World, robots: np.ndarray) -> np.ndarray:
    """``int32 (len(robots), H, W)``: each robot's breadth-first distance to its current goal
    on the world's static map (-1 where unreachable; ``World.distances_to``)."""
    out = np.empty((len(robots), world.height, world.width), dtype=np.int32)
    for k, i in enumerate(np.asarray(robots).tolist()):
        out[k] = world.distances_to(world.goals[i])
    return out


@numba.njit(cache=True, nogil=True)
def _fill_guidance(dist, positions, robots, rows, radius, first, out):  # pragma: no cover
    """Channels ``first .. first + 3`` of ``robots``' views, written into ``out[rows[k]]``
    (zeros on entry): 1 where a step in that direction lowers the robot's distance to its goal
    by one (``dist[k]`` is robot ``robots[k]``'s)."""
    height, width = dist.shape[1], dist.shape[2]
    size_r, size_c = out.shape[2], out.shape[3]
    for k in range(robots.shape[0]):
        i = robots[k]
        r0 = positions[i, 0] - radius if radius >= 0 else 0
        c0 = positions[i, 1] - radius if radius >= 0 else 0
        for a in range(size_r):
            rr = r0 + a
            if rr < 0 or rr >= height:
                continue
            for b in range(size_c):
                cc = c0 + b
                if cc < 0 or cc >= width:
                    continue
                here = dist[k, rr, cc]
                if here <= 0:
                    continue  # an obstacle, cut off, or the goal itself
                for d in range(4):
                    nr, nc = rr + _DR[d], cc + _DC[d]
                    if 0 <= nr < height and 0 <= nc < width and dist[k, nr, nc] == here - 1:
                        out[rows[k], first + d, a, b] = 1.0


@numba.njit(cache=True, nogil=True)
def _fill_stacked(
    obstacles, moving_grid, robot_grid, positions, goals, headings, robots, radius, with_ahead, out
):
    worlds, n = robots.shape
    for w in range(worlds):
        chosen = np.flatnonzero(robots[w])
        if chosen.shape[0] == 0:
            continue
        everyone = chosen.shape[0] == n
        if everyone:  # straight into the world's rows
            target = out[w]
            target[...] = 0
        else:  # into a scratch block, then to the chosen robots' rows
            target = np.zeros_like(out[w, : chosen.shape[0]])
        _fill(
            obstacles[w],
            moving_grid[w],
            robot_grid[w],
            positions[w],
            goals[w],
            headings[w],
            chosen,
            radius,
            with_ahead,
            target,
        )
        if not everyone:
            for k in range(chosen.shape[0]):
                out[w, chosen[k]] = target[k]


_DR = DIRECTIONS[:, 0].copy()
_DC = DIRECTIONS[:, 1].copy()


@numba.njit(cache=True, nogil=True)
def _fill(
    obstacles, moving_grid, robot_grid, positions, goals, headings, robots, radius, with_ahead, out
):
    """Write the observations of ``robots`` into ``out`` (zeros on entry). ``radius < 0`` means
    the global view."""
    height, width = obstacles.shape
    size_r, size_c = out.shape[2], out.shape[3]
    if radius < 0:
        _fill_global(obstacles, moving_grid, robot_grid, robots, out)
    for k in range(robots.shape[0]):
        i = robots[k]
        r, c = positions[i, 0], positions[i, 1]
        # Crop origin in map coordinates: the global view starts at (0, 0).
        r0 = r - radius if radius >= 0 else 0
        c0 = c - radius if radius >= 0 else 0
        if radius >= 0:  # a local crop reads the map per robot (the global view: above)
            for a in range(size_r):
                rr = r0 + a
                for b in range(size_c):
                    cc = c0 + b
                    if rr < 0 or rr >= height or cc < 0 or cc >= width:
                        out[k, 0, a, b] = 1.0  # outside the map reads as obstacle
                        continue
                    if obstacles[rr, cc]:
                        out[k, 0, a, b] = 1.0
                    if moving_grid[rr, cc]:
                        out[k, 1, a, b] = 1.0
                    j = robot_grid[rr, cc]
                    if j >= 0 and j != i:
                        out[k, 2, a, b] = 1.0
        out[k, 3, r - r0, c - c0] = 1.0
        # A goal outside a local crop is drawn on the nearest border cell.
        gr = min(max(goals[i, 0] - r0, 0), size_r - 1)
        gc = min(max(goals[i, 1] - c0, 0), size_c - 1)
        out[k, 4, gr, gc] = 1.0
        if with_ahead:
            ar, ac = r - r0 + _DR[headings[i]], c - c0 + _DC[headings[i]]
            if 0 <= ar < size_r and 0 <= ac < size_c:
                out[k, 5, ar, ac] = 1.0


@numba.njit(cache=True, nogil=True)
def _fill_global(obstacles, moving_grid, robot_grid, robots, out):
    """Channels 0-2 of global views: the map is read once for all ``robots`` (the per-robot
    loop of ``_fill`` reads it once per robot)."""
    height, width = obstacles.shape
    count = robots.shape[0]
    for rr in range(height):
        for cc in range(width):
            if obstacles[rr, cc]:
                for k in range(count):
                    out[k, 0, rr, cc] = 1.0
            if moving_grid[rr, cc]:
                for k in range(count):
                    out[k, 1, rr, cc] = 1.0
            j = robot_grid[rr, cc]
            if j >= 0:
                for k in range(count):
                    if j != robots[k]:
                        out[k, 2, rr, cc] = 1.0


def as_unit_float(images: np.ndarray) -> np.ndarray:
    """The env's observations as ``float32`` 0/1 images whichever ``observation_dtype`` made
    them (``"uint8"``: 0/255 bytes), for networks that read 0/1."""
    if images.dtype == np.uint8:
        return images.astype(np.float32) / np.float32(255)
    return images


def build_state(world: World) -> np.ndarray:
    """Global image for centralised methods: ``float32 (4, H, W)``, channels ``STATE_CHANNELS``
    (goals of live robots only)."""
    state = np.zeros((4, world.height, world.width), dtype=np.float32)
    state[0] = world.obstacles
    if len(world.moving_positions):
        state[1, world.moving_positions[:, 0], world.moving_positions[:, 1]] = 1.0
    on = world.on_grid
    state[2, world.positions[on, 0], world.positions[on, 1]] = 1.0
    live = world.live
    state[3, world.goals[live, 0], world.goals[live, 1]] = 1.0
    return state
