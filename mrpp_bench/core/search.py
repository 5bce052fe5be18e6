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


@numba.njit(cache=True, nogil=True, inline="always")
def _heap_push(heap: np.ndarray, size: int, key: int) -> int:
    i = size
    heap[i] = key
    while i > 0:
        parent = (i - 1) >> 1
        if heap[parent] <= key:
            break
        heap[i] = heap[parent]
        i = parent
    heap[i] = key
    return size + 1


@numba.njit(cache=True, nogil=True, inline="always")
def _heap_pop(heap: np.ndarray, size: int) -> tuple[int, int]:
    top = heap[0]
    size -= 1
    last = heap[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and heap[child + 1] < heap[child]:
            child += 1
        if heap[child] >= last:
            break
        heap[i] = heap[child]
        i = child
    if size > 0:
        heap[i] = last
    return top, size


@numba.njit(cache=True, nogil=True)
def _pair_lengths(obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray, out: np.ndarray):
    """A* (Manhattan, ties towards larger g) from each start to its goal; -1 if unreachable."""
    height, width = obstacles.shape
    cells = height * width
    g = np.empty(cells, dtype=np.int64)
    seen = np.zeros(cells, dtype=np.int32)  # search stamp: g is valid for this search
    closed = np.zeros(cells, dtype=np.int32)
    heap = np.empty(4 * cells + 4, dtype=np.int64)
    # key = (f * (cells + 1) + (cells - g)) * cells + cell: smallest f, then largest g.
    for p in range(starts.shape[0]):
        sr, sc, gr, gc = starts[p, 0], starts[p, 1], goals[p, 0], goals[p, 1]
        out[p] = -1
        if obstacles[sr, sc] or obstacles[gr, gc]:
            continue
        mark = p + 1
        start, goal = sr * width + sc, gr * width + gc
        g[start] = 0
        seen[start] = mark
        f0 = abs(sr - gr) + abs(sc - gc)
        size = _heap_push(heap, 0, (f0 * (cells + 1) + cells) * cells + start)
        while size > 0:
            key, size = _heap_pop(heap, size)
            cell = key % cells
            if closed[cell] == mark:
                continue  # stale entry
            closed[cell] = mark
            if cell == goal:
                out[p] = g[cell]
                break
            r, c = cell // width, cell % width
            ng = g[cell] + 1
            for k in range(4):
                nr, nc = r + _DR[k], c + _DC[k]
                if nr < 0 or nr >= height or nc < 0 or nc >= width or obstacles[nr, nc]:
                    continue
                n = nr * width + nc
                if closed[n] == mark or (seen[n] == mark and g[n] <= ng):
                    continue
                seen[n] = mark
                g[n] = ng
                f = ng + abs(nr - gr) + abs(nc - gc)
                size = _heap_push(heap, size, (f * (cells + 1) + (cells - ng)) * cells + n)


def pair_distances(obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """4-connected shortest path length from each ``starts[i]`` to ``goals[i]`` (A*).

    Returns:
        ``int64 (N,)``; ``UNREACHABLE`` (-1) where the goal cannot be reached.
    """
    grid = np.ascontiguousarray(obstacles, dtype=np.bool_)
    out = np.empty(len(starts), dtype=np.int64)
    _pair_lengths(
        grid,
        np.ascontiguousarray(starts, dtype=np.int64).reshape(-1, 2),
        np.ascontiguousarray(goals, dtype=np.int64).reshape(-1, 2),
        out,
    )
    return out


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
