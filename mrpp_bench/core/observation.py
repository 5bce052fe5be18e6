"""Observation images: ``float32 (C, H, W)`` per robot, channels in a fixed order.

Channels: 0 static obstacles, 1 moving obstacles, 2 other robots, 3 self, 4 own goal, and with
relative actions 5 the cell ahead. ``global`` views show the whole map; ``local`` views a
``(2r+1, 2r+1)`` crop centred on the robot where outside-the-map reads as a static obstacle and a
goal outside the crop is drawn at the nearest cell of the crop's border (as POGEMA does).
"""

from __future__ import annotations

import numpy as np

from mrpp_bench.core.world import DIRECTIONS, World

CHANNELS = ("static_obstacles", "moving_obstacles", "other_robots", "self", "goal", "ahead")
STATE_CHANNELS = ("static_obstacles", "moving_obstacles", "robots", "goals")


class ObservationBuilder:
    """Builds the observations of all robots of a world at once.

    Args:
        view: ``global`` or ``local``.
        radius: Local view radius.
        with_ahead: Add the cell-ahead channel (relative actions).
    """

    def __init__(self, view: str, radius: int, with_ahead: bool) -> None:
        self.local = view == "local"
        self.radius = radius
        self.num_channels = 6 if with_ahead else 5
        self.with_ahead = with_ahead
        self._padded: np.ndarray | None = None

    def shape(self, height: int, width: int) -> tuple[int, int, int]:
        """Observation shape for a map of ``height x width``."""
        if self.local:
            k = 2 * self.radius + 1
            return (self.num_channels, k, k)
        return (self.num_channels, height, width)

    def reset(self, world: World) -> None:
        """Cache what does not change during an episode (the padded static layer)."""
        if self.local:
            r = self.radius
            h, w = world.height, world.width
            padded = np.zeros((3, h + 2 * r, w + 2 * r), dtype=np.float32)
            padded[0] = 1.0
            padded[0, r : r + h, r : r + w] = world.obstacles
            self._padded = padded

    def build(self, world: World, robots: np.ndarray) -> np.ndarray:
        """Observations of the robots with indices ``robots``: ``float32 (len, C, h, w)``."""
        if self.local:
            return self._build_local(world, robots)
        return self._build_global(world, robots)

    def _base_layers(self, world: World, out: np.ndarray, r0: int, c0: int) -> None:
        out[1, r0 : r0 + world.height, c0 : c0 + world.width] = 0.0
        out[2, r0 : r0 + world.height, c0 : c0 + world.width] = 0.0
        if len(world.moving_positions):
            out[1, world.moving_positions[:, 0] + r0, world.moving_positions[:, 1] + c0] = 1.0
        on = world.on_grid
        out[2, world.positions[on, 0] + r0, world.positions[on, 1] + c0] = 1.0

    def _build_global(self, world: World, robots: np.ndarray) -> np.ndarray:
        h, w = world.height, world.width
        base = np.empty((3, h, w), dtype=np.float32)
        base[0] = world.obstacles
        self._base_layers(world, base, 0, 0)
        n = len(robots)
        obs = np.zeros((n, self.num_channels, h, w), dtype=np.float32)
        obs[:, :3] = base
        rows, cols = world.positions[robots, 0], world.positions[robots, 1]
        ar = np.arange(n)
        obs[ar, 2, rows, cols] = 0.0
        obs[ar, 3, rows, cols] = 1.0
        obs[ar, 4, world.goals[robots, 0], world.goals[robots, 1]] = 1.0
        if self.with_ahead:
            ahead = world.positions[robots] + DIRECTIONS[world.headings[robots]]
            inside = (ahead[:, 0] >= 0) & (ahead[:, 0] < h) & (ahead[:, 1] >= 0) & (ahead[:, 1] < w)
            obs[ar[inside], 5, ahead[inside, 0], ahead[inside, 1]] = 1.0
        return obs

    def _build_local(self, world: World, robots: np.ndarray) -> np.ndarray:
        r = self.radius
        k = 2 * r + 1
        padded = self._padded
        if padded is None:
            raise RuntimeError("ObservationBuilder.reset(world) must be called before build")
        self._base_layers(world, padded, r, r)
        windows = np.lib.stride_tricks.sliding_window_view(padded, (k, k), axis=(1, 2))
        rows, cols = world.positions[robots, 0], world.positions[robots, 1]
        n = len(robots)
        obs = np.zeros((n, self.num_channels, k, k), dtype=np.float32)
        # windows[:, row, col] is the crop centred on (row, col) of the unpadded map.
        obs[:, :3] = windows[:, rows, cols].transpose(1, 0, 2, 3)
        ar = np.arange(n)
        obs[:, 2, r, r] = 0.0
        obs[:, 3, r, r] = 1.0
        goal_r = np.clip(world.goals[robots, 0] - rows + r, 0, k - 1)
        goal_c = np.clip(world.goals[robots, 1] - cols + r, 0, k - 1)
        obs[ar, 4, goal_r, goal_c] = 1.0
        if self.with_ahead:
            ahead = DIRECTIONS[world.headings[robots]] + r
            obs[ar, 5, ahead[:, 0], ahead[:, 1]] = 1.0
        return obs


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
