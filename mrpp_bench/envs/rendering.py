"""Colours and the pixel frame shared by ``render_mode="rgb_array"``, animations, figures and
Rerun recordings, so a robot has one colour everywhere.

Robot ``i`` is ``ROBOT_PALETTE[i % len(ROBOT_PALETTE)]``: colorcet's Glasbey palette for white
backgrounds without greys or light colours (``glasbey_bw_minc_20_maxl_70``: 256 colours picked in
order to be told apart), less the few that come near the free (white), wall (grey) or
moving-obstacle (black) colour, which leaves 187. A robot's goal is an outlined square in its
colour.
"""

from __future__ import annotations

import colorcet
import numpy as np

FREE_COLOUR = np.array([255, 255, 255], dtype=np.uint8)
WALL_COLOUR = np.array([120, 120, 120], dtype=np.uint8)
MOVING_COLOUR = np.array([0, 0, 0], dtype=np.uint8)
#: A robot colour at least this far (RGB distance) from the free, wall and obstacle colours.
MIN_CONTRAST = 80


def _robot_palette() -> np.ndarray:
    glasbey = np.round(np.asarray(colorcet.glasbey_bw_minc_20_maxl_70) * 255).astype(np.int64)
    others = np.stack([FREE_COLOUR, WALL_COLOUR, MOVING_COLOUR]).astype(np.int64)
    contrast = np.linalg.norm(glasbey[:, None] - others[None], axis=-1).min(axis=1)
    return glasbey[contrast > MIN_CONTRAST].astype(np.uint8)


#: Robot colours (RGB, uint8), indexed by robot number modulo their count (187).
ROBOT_PALETTE = _robot_palette()
#: Pixels per cell of ``render_mode="rgb_array"``.
CELL_PX = 8
#: Width in pixels of a goal's outline (of ``CELL_PX``).
GOAL_BORDER_PX = 2


def robot_colour(index: int) -> np.ndarray:
    """RGB (uint8) of robot ``index`` (``robot_{index}``)."""
    return ROBOT_PALETTE[index % len(ROBOT_PALETTE)]


def paint_frame(
    obstacles: np.ndarray,
    moving: np.ndarray,
    robot_cells: np.ndarray,
    robot_ids: np.ndarray,
    goal_cells: np.ndarray,
    goal_ids: np.ndarray,
    cell_px: int = CELL_PX,
) -> np.ndarray:
    """Draw one frame as an ``(H * cell_px, W * cell_px, 3)`` uint8 image.

    Walls grey, moving obstacles black discs, each robot a filled square in its colour, each
    goal an outlined square in its robot's colour (goals first, so a robot covers its goal;
    where goals coincide the lowest robot index is drawn last, on top).

    Args:
        obstacles: ``(H, W)`` bool static obstacles.
        moving: ``(M, 2)`` moving-obstacle cells.
        robot_cells: ``(R, 2)`` cells of the robots on the grid.
        robot_ids: ``(R,)`` their robot indices (for the colour).
        goal_cells: ``(K, 2)`` goal cells to draw.
        goal_ids: ``(K,)`` the index of the robot each goal belongs to.
        cell_px: Pixels per cell (at least 4, so an outline leaves an inside).
    """
    if cell_px < 4:
        raise ValueError(f"cell_px={cell_px}: give at least 4 so goals show as outlines")
    height, width = obstacles.shape
    cells = np.where(np.asarray(obstacles, dtype=bool)[..., None], WALL_COLOUR, FREE_COLOUR)
    image = np.ascontiguousarray(
        np.broadcast_to(cells[:, None, :, None, :], (height, cell_px, width, cell_px, 3))
    ).astype(np.uint8)
    border = max(1, min(GOAL_BORDER_PX, cell_px // 4))
    ring = np.ones((cell_px, cell_px), dtype=bool)
    ring[border:-border, border:-border] = False
    goal_cells = np.asarray(goal_cells, dtype=np.int64).reshape(-1, 2)
    order = np.argsort(-np.asarray(goal_ids, dtype=np.int64), kind="stable")
    for k in order.tolist():
        r, c = goal_cells[k]
        image[r, :, c][ring] = robot_colour(int(goal_ids[k]))
    # A disc for moving obstacles: its shape tells it from a robot or a wall at a glance.
    y, x = np.mgrid[:cell_px, :cell_px] + 0.5 - cell_px / 2
    disc = (y**2 + x**2) <= (cell_px / 2) ** 2
    for r, c in np.asarray(moving, dtype=np.int64).reshape(-1, 2).tolist():
        image[r, :, c][disc] = MOVING_COLOUR
    robot_cells = np.asarray(robot_cells, dtype=np.int64).reshape(-1, 2)
    ids = np.asarray(robot_ids, dtype=np.int64)
    if len(ids):
        image[robot_cells[:, 0], :, robot_cells[:, 1]] = ROBOT_PALETTE[ids % len(ROBOT_PALETTE)][
            :, None, None, :
        ]
    return image.reshape(height * cell_px, width * cell_px, 3)
