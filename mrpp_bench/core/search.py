"""Compiled grid searches: BFS distances, connected components, and the A* loop.

The world needs these at every reset (reachability of goals and the optimal length L*), so they are
compiled with numba; a reset of 64 robots on 64x64 runs 64 searches.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Distance reported for unreachable cells.
UNREACHABLE = -1

_DR = np.array([-1, 1, 0, 0], dtype=np.int64)
_DC = np.array([0, 0, -1, 1], dtype=np.int64)
# With diagonals: the four orthogonal moves first, then the diagonals.
_DR8 = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DC8 = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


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
def _less(f1: float, g1: float, c1: int, f2: float, g2: float, c2: int) -> bool:
    # Smaller f first; on equal f the larger g; then the lower cell index.
    if f1 != f2:
        return f1 < f2
    if g1 != g2:
        return g1 > g2
    return c1 < c2


@numba.njit(cache=True, nogil=True, inline="always")
def _heuristic(dr: int, dc: int, diagonal: bool) -> float:
    if diagonal:
        return max(dr, dc) + (math.sqrt(2.0) - 1.0) * min(dr, dc)
    return float(dr + dc)


@numba.njit(cache=True, nogil=True)
def astar_kernel(obstacles, start, goal, diagonal, parent, expanded):
    """A* from flat cell ``start`` to ``goal``: 4-connected (Manhattan) or, with ``diagonal``,
    8-connected with octile costs and no corner cutting. Ties on f go to the larger g, then the
    lower cell index. Writes parents and the expanded cells in order (an expansion is a
    non-stale pop, goal included); returns ``(cost, expansions)``, cost ``inf`` if unreachable.
    """
    height, width = obstacles.shape
    cells = height * width
    g = np.full(cells, np.inf)
    closed = np.zeros(cells, dtype=np.bool_)
    cap = 8 * cells + 8
    heap_f = np.empty(cap)
    heap_g = np.empty(cap)
    heap_c = np.empty(cap, dtype=np.int64)
    gr, gc = goal // width, goal % width
    sqrt2 = math.sqrt(2.0)
    moves = 8 if diagonal else 4

    g[start] = 0.0
    parent[start] = -1
    sr, sc = start // width, start % width
    h0 = _heuristic(abs(sr - gr), abs(sc - gc), diagonal)
    heap_f[0], heap_g[0], heap_c[0] = h0, 0.0, start
    size = 1
    count = 0
    while size > 0:
        # pop
        g_top, cell = heap_g[0], heap_c[0]
        size -= 1
        lf, lg, lc = heap_f[size], heap_g[size], heap_c[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            if child + 1 < size and _less(
                heap_f[child + 1],
                heap_g[child + 1],
                heap_c[child + 1],
                heap_f[child],
                heap_g[child],
                heap_c[child],
            ):
                child += 1
            if not _less(heap_f[child], heap_g[child], heap_c[child], lf, lg, lc):
                break
            heap_f[i], heap_g[i], heap_c[i] = heap_f[child], heap_g[child], heap_c[child]
            i = child
        if size > 0:
            heap_f[i], heap_g[i], heap_c[i] = lf, lg, lc
        if closed[cell] or g_top > g[cell]:
            continue  # stale entry
        closed[cell] = True
        expanded[count] = cell
        count += 1
        if cell == goal:
            return g[cell], count
        r, c = cell // width, cell % width
        for k in range(moves):
            nr, nc = r + _DR8[k], c + _DC8[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width or obstacles[nr, nc]:
                continue
            if k >= 4:
                # No corner cutting: both orthogonal cells must be free.
                if obstacles[r, nc] or obstacles[nr, c]:
                    continue
                ng = g_top + sqrt2
            else:
                ng = g_top + 1.0
            n = nr * width + nc
            if closed[n] or ng >= g[n]:
                continue
            g[n] = ng
            parent[n] = cell
            h = _heuristic(abs(nr - gr), abs(nc - gc), diagonal)
            # push
            f = ng + h
            j = size
            size += 1
            while j > 0:
                p = (j - 1) >> 1
                if not _less(f, ng, n, heap_f[p], heap_g[p], heap_c[p]):
                    break
                heap_f[j], heap_g[j], heap_c[j] = heap_f[p], heap_g[p], heap_c[p]
                j = p
            heap_f[j], heap_g[j], heap_c[j] = f, ng, n
    return np.inf, count


@numba.njit(cache=True, nogil=True)
def reconstruct_path(parent, start, goal, out):
    """Write the path goal -> start backwards into ``out`` and return its length."""
    length = 0
    cell = goal
    while True:
        out[length] = cell
        length += 1
        if cell == start:
            break
        cell = parent[cell]
    out[:length] = out[:length][::-1].copy()
    return length


@numba.njit(cache=True, nogil=True)
def _pair_lengths(obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray, out: np.ndarray):
    width = obstacles.shape[1]
    parent = np.empty(obstacles.size, dtype=np.int64)
    expanded = np.empty(obstacles.size, dtype=np.int64)
    for p in range(starts.shape[0]):
        out[p] = -1
        sr, sc, gr, gc = starts[p, 0], starts[p, 1], goals[p, 0], goals[p, 1]
        if obstacles[sr, sc] or obstacles[gr, gc]:
            continue
        cost, _ = astar_kernel(obstacles, sr * width + sc, gr * width + gc, False, parent, expanded)
        if cost < np.inf:
            out[p] = int(cost)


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
