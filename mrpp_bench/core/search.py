"""Compiled breadth-first searches on 4-connected grids: distances and connected components.

The world needs these at every reset (reachability of goals and the optimal length L*), so they are
compiled with numba; a reset of 64 robots on 64x64 runs 64 searches.
"""

from __future__ import annotations

import numba
import numpy as np

#: Distance reported for unreachable cells.
UNREACHABLE = -1

_DR = np.array([-1, 1, 0, 0], dtype=np.int64)
_DC = np.array([0, 0, -1, 1], dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def _bfs(obstacles: np.ndarray, source_r: int, source_c: int, dist: np.ndarray) -> None:
    height, width = obstacles.shape
    queue = np.empty(height * width, dtype=np.int64)
    dist[:, :] = -1
    dist[source_r, source_c] = 0
    queue[0] = source_r * width + source_c
    head, tail = 0, 1
    while head < tail:
        cell = queue[head]
        head += 1
        r, c = cell // width, cell % width
        d = dist[r, c] + 1
        for k in range(4):
            nr, nc = r + _DR[k], c + _DC[k]
            if 0 <= nr < height and 0 <= nc < width and not obstacles[nr, nc] and dist[nr, nc] < 0:
                dist[nr, nc] = d
                queue[tail] = nr * width + nc
                tail += 1


@numba.njit(cache=True, nogil=True)
def _label(obstacles: np.ndarray, labels: np.ndarray) -> int:
    height, width = obstacles.shape
    queue = np.empty(height * width, dtype=np.int64)
    labels[:, :] = -1
    count = 0
    for sr in range(height):
        for sc in range(width):
            if obstacles[sr, sc] or labels[sr, sc] >= 0:
                continue
            labels[sr, sc] = count
            queue[0] = sr * width + sc
            head, tail = 0, 1
            while head < tail:
                cell = queue[head]
                head += 1
                r, c = cell // width, cell % width
                for k in range(4):
                    nr, nc = r + _DR[k], c + _DC[k]
                    if (
                        0 <= nr < height
                        and 0 <= nc < width
                        and not obstacles[nr, nc]
                        and labels[nr, nc] < 0
                    ):
                        labels[nr, nc] = count
                        queue[tail] = nr * width + nc
                        tail += 1
            count += 1
    return count


def bfs_distances(obstacles: np.ndarray, source: tuple[int, int]) -> np.ndarray:
    """4-connected step distance from ``source`` to every cell.

    Args:
        obstacles: Boolean ``(H, W)`` array, True where blocked.
        source: ``(row, col)`` of a free cell.

    Returns:
        An ``int32 (H, W)`` array; ``UNREACHABLE`` (-1) for cells that cannot be reached
        (obstacles included).
    """
    grid = np.ascontiguousarray(obstacles, dtype=np.bool_)
    dist = np.empty(grid.shape, dtype=np.int32)
    _bfs(grid, int(source[0]), int(source[1]), dist)
    return dist


def connected_components(obstacles: np.ndarray) -> tuple[np.ndarray, int]:
    """Label the 4-connected components of free cells.

    Returns:
        ``(labels, count)``: an ``int32 (H, W)`` array with -1 on obstacles and component ids
        ``0..count-1`` elsewhere.
    """
    grid = np.ascontiguousarray(obstacles, dtype=np.bool_)
    labels = np.empty(grid.shape, dtype=np.int32)
    count = _label(grid, labels)
    return labels, int(count)
