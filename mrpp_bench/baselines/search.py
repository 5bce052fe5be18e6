"""A* on grids, compiled with numba.

4-connected moves cost 1 with the Manhattan heuristic; 8-connected moves cost 1 or sqrt(2) with
the octile heuristic and no corner cutting (a diagonal needs both orthogonal cells free), which is
what MovingAI ``.scen`` optimal lengths use. Ties on f go to the larger g, then to the lower cell
index, so results are deterministic. An expansion is a non-stale pop from OPEN, goal included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

SQRT2 = math.sqrt(2.0)
# Neighbour offsets: the four orthogonal moves first, then the diagonals.
_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class SearchResult:
    """Result of one search.

    Attributes:
        path: ``int64 (L, 2)`` cells from start to goal inclusive; empty if there is no path.
        cost: Path cost (moves for 4-connected, octile length for 8-connected); ``inf`` if none.
        expansions: Non-stale pops from OPEN, goal included.
        expanded: ``int64 (expansions, 2)`` the expanded cells in order.
    """

    path: np.ndarray
    cost: float
    expansions: int
    expanded: np.ndarray

    @property
    def found(self) -> bool:
        return len(self.path) > 0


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
def _astar_kernel(obstacles, start, goal, diagonal, parent, expanded):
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
            nr, nc = r + _DR[k], c + _DC[k]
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
def _reconstruct(parent, start, goal, out):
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


def _cell(obstacles: np.ndarray, cell: tuple[int, int], what: str) -> int:
    r, c = int(cell[0]), int(cell[1])
    height, width = obstacles.shape
    if not (0 <= r < height and 0 <= c < width):
        raise ValueError(f"{what} {cell} is outside the {height}x{width} map")
    if obstacles[r, c]:
        raise ValueError(f"{what} {cell} is an obstacle")
    return r * width + c


def astar(
    obstacles: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    connectivity: int = 4,
) -> SearchResult:
    """Shortest path from ``start`` to ``goal`` on a grid.

    Args:
        obstacles: Boolean ``(H, W)``, True where blocked.
        start: ``(row, col)`` free cell.
        goal: ``(row, col)`` free cell.
        connectivity: 4 (cost 1, Manhattan) or 8 (octile costs, no corner cutting).

    Raises:
        ValueError: for a start or goal outside the map or on an obstacle, or a bad connectivity.
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
    grid = np.ascontiguousarray(obstacles, dtype=np.bool_)
    s, t = _cell(grid, start, "start"), _cell(grid, goal, "goal")
    width = grid.shape[1]
    parent = np.empty(grid.size, dtype=np.int64)
    expanded = np.empty(grid.size, dtype=np.int64)
    cost, count = _astar_kernel(grid, s, t, connectivity == 8, parent, expanded)
    order = expanded[:count]
    expanded_cells = np.stack(np.divmod(order, width), axis=1)
    if not math.isfinite(cost):
        return SearchResult(np.zeros((0, 2), dtype=np.int64), math.inf, int(count), expanded_cells)
    flat = np.empty(grid.size, dtype=np.int64)
    flat = flat[: _reconstruct(parent, s, t, flat)]
    return SearchResult(
        np.stack(np.divmod(flat, width), axis=1), float(cost), int(count), expanded_cells
    )
