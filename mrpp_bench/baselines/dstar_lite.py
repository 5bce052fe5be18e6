"""D* Lite (Koenig and Likhachev 2002, the optimised version with the key modifier km), compiled.

Costs are integers: 1 per move on 4-connected grids, 10 orthogonal and 14 diagonal on 8-connected
grids (no corner cutting), because float sqrt(2) costs break the equality tests the algorithm
relies on. The search runs from the goal, so ``g`` and ``rhs`` are distances *to* the goal and the
robot's cell is the start. Path costs are read from ``rhs(start)``.

Two kinds of work are counted apart: ``expansions`` (a vertex taken off OPEN and made consistent
or under-consistent, the goal included) and ``key_updates`` (a vertex taken off OPEN only to be put
back with a recomputed key).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

INF = np.int64(2**60)
_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


@numba.njit(cache=True, nogil=True, inline="always")
def _h(width, a, b, diagonal):
    dr = abs(a // width - b // width)
    dc = abs(a % width - b % width)
    if diagonal:
        return 10 * max(dr, dc) + 4 * min(dr, dc)
    return dr + dc


@numba.njit(cache=True, nogil=True, inline="always")
def _edge(blocked, width, height, u, k, diagonal):
    """Neighbour of ``u`` in direction ``k`` and the edge cost (INF if blocked), or -1."""
    r, c = u // width, u % width
    nr, nc = r + _DR[k], c + _DC[k]
    if nr < 0 or nr >= height or nc < 0 or nc >= width:
        return -1, INF
    v = nr * width + nc
    if blocked[u] or blocked[v]:
        return v, INF
    if k >= 4:
        if blocked[r * width + nc] or blocked[nr * width + c]:
            return v, INF
        return v, 14
    return v, 10 if diagonal else 1


@numba.njit(cache=True, nogil=True, inline="always")
def _before(a1, a2, a3, b1, b2, b3):
    """Lexicographic (k1, k2, cell) order."""
    if a1 != b1:
        return a1 < b1
    if a2 != b2:
        return a2 < b2
    return a3 < b3


@numba.njit(cache=True, nogil=True)
def _push(heap, size, k1, k2, cell):
    """Push onto the binary heap ``heap`` (rows k1, k2, cell), growing it when full."""
    if size >= heap.shape[1]:
        bigger = np.empty((3, 2 * heap.shape[1]), dtype=np.int64)
        bigger[:, :size] = heap[:, :size]
        heap = bigger
    j = size
    while j > 0:
        p = (j - 1) >> 1
        if not _before(k1, k2, cell, heap[0, p], heap[1, p], heap[2, p]):
            break
        heap[0, j], heap[1, j], heap[2, j] = heap[0, p], heap[1, p], heap[2, p]
        j = p
    heap[0, j], heap[1, j], heap[2, j] = k1, k2, cell
    return size + 1, heap


@numba.njit(cache=True, nogil=True)
def _pop(heap, size):
    size -= 1
    l1, l2, lc = heap[0, size], heap[1, size], heap[2, size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and _before(
            heap[0, child + 1],
            heap[1, child + 1],
            heap[2, child + 1],
            heap[0, child],
            heap[1, child],
            heap[2, child],
        ):
            child += 1
        if not _before(heap[0, child], heap[1, child], heap[2, child], l1, l2, lc):
            break
        heap[0, i], heap[1, i], heap[2, i] = heap[0, child], heap[1, child], heap[2, child]
        i = child
    if size > 0:
        heap[0, i], heap[1, i], heap[2, i] = l1, l2, lc
    return size


@numba.njit(cache=True, nogil=True)
def _update_vertex(s, g, rhs, key1, key2, in_open, heap, size, start, km, width, diagonal):
    if g[s] != rhs[s]:
        m = min(g[s], rhs[s])
        k1 = m + _h(width, start, s, diagonal) + km
        key1[s], key2[s] = k1, m
        in_open[s] = True
        return _push(heap, size, k1, m, s)
    in_open[s] = False
    return size, heap


@numba.njit(cache=True, nogil=True)
def _best_successor_cost(blocked, width, height, u, g, moves, diagonal):
    best = INF
    for k in range(moves):
        v, cost = _edge(blocked, width, height, u, k, diagonal)
        if v >= 0 and cost < INF and g[v] < INF and cost + g[v] < best:
            best = cost + g[v]
    return best


@numba.njit(cache=True, nogil=True)
def _compute(
    blocked,
    width,
    height,
    diagonal,
    start,
    goal,
    km,
    g,
    rhs,
    key1,
    key2,
    in_open,
    heap,
    size,
    stamp,
    call_id,
    searched,
    counters,
):
    """ComputeShortestPath; returns the new heap size and heap array."""
    moves = 8 if diagonal else 4
    n_searched = 0
    while True:
        # Drop stale entries (lazy deletion) so that the top is a live OPEN vertex.
        while size > 0:
            c = heap[2, 0]
            if in_open[c] and key1[c] == heap[0, 0] and key2[c] == heap[1, 0]:
                break
            size = _pop(heap, size)
        if size == 0:
            break
        m = min(g[start], rhs[start])
        ks1 = m + _h(width, start, start, diagonal) + km if m < INF else INF
        t1, t2, u = heap[0, 0], heap[1, 0], heap[2, 0]
        if not (_before(t1, t2, 0, ks1, m, 0) or rhs[start] > g[start]):
            break
        mu = min(g[u], rhs[u])
        n1 = mu + _h(width, start, u, diagonal) + km
        if _before(t1, t2, 0, n1, mu, 0):
            # The key was out of date (km grew): put it back with the new key.
            key1[u], key2[u] = n1, mu
            size = _pop(heap, size)
            size, heap = _push(heap, size, n1, mu, u)
            counters[1] += 1
            continue
        counters[0] += 1
        if stamp[u] != call_id:
            stamp[u] = call_id
            searched[n_searched] = u
            n_searched += 1
        size = _pop(heap, size)
        in_open[u] = False
        if g[u] > rhs[u]:
            g[u] = rhs[u]
            for k in range(moves):
                s, cost = _edge(blocked, width, height, u, k, diagonal)
                if s < 0 or s == goal or cost >= INF:
                    continue
                if cost + g[u] < rhs[s]:
                    rhs[s] = cost + g[u]
                size, heap = _update_vertex(
                    s, g, rhs, key1, key2, in_open, heap, size, start, km, width, diagonal
                )
        else:
            g_old = g[u]
            g[u] = INF
            for k in range(moves + 1):
                if k < moves:
                    s, cost = _edge(blocked, width, height, u, k, diagonal)
                    if s < 0:
                        continue
                else:
                    s, cost = u, 0
                if s != goal and (k == moves or (cost < INF and rhs[s] == cost + g_old)):
                    rhs[s] = (
                        INF
                        if blocked[s]
                        else _best_successor_cost(blocked, width, height, s, g, moves, diagonal)
                    )
                size, heap = _update_vertex(
                    s, g, rhs, key1, key2, in_open, heap, size, start, km, width, diagonal
                )
    counters[2] = n_searched
    return size, heap


@numba.njit(cache=True, nogil=True)
def _apply_changes(
    blocked,
    width,
    height,
    diagonal,
    cells,
    values,
    goal,
    start,
    km,
    g,
    rhs,
    key1,
    key2,
    in_open,
    heap,
    size,
):
    """Apply every ``(cells[i], values[i])`` change in one call, one cell at a time: block or
    free the cell and repair rhs around it (every edge that changed touches it)."""
    moves = 8 if diagonal else 4
    applied = 0
    for i in range(cells.shape[0]):
        cell = cells[i]
        if blocked[cell] == values[i]:
            continue
        blocked[cell] = values[i]
        applied += 1
        r0, c0 = cell // width, cell % width
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                r, c = r0 + dr, c0 + dc
                if r < 0 or r >= height or c < 0 or c >= width:
                    continue
                u = r * width + c
                if u != goal:
                    rhs[u] = (
                        INF
                        if blocked[u]
                        else _best_successor_cost(blocked, width, height, u, g, moves, diagonal)
                    )
                size, heap = _update_vertex(
                    u, g, rhs, key1, key2, in_open, heap, size, start, km, width, diagonal
                )
    return applied, size, heap


@numba.njit(cache=True, nogil=True)
def _extract_path(blocked, width, height, diagonal, start, goal, g, out):
    moves = 8 if diagonal else 4
    cur = start
    out[0] = cur
    length = 1
    while cur != goal:
        if length >= out.shape[0]:
            return -1
        best, best_v = INF, -1
        for k in range(moves):
            v, cost = _edge(blocked, width, height, cur, k, diagonal)
            if v >= 0 and cost < INF and g[v] < INF and cost + g[v] < best:
                best, best_v = cost + g[v], v
        if best_v < 0:
            return -1
        cur = best_v
        out[length] = cur
        length += 1
    return length


@dataclass(frozen=True)
class DStarStats:
    """Cumulative work of a ``DStarLite`` planner."""

    expansions: int
    key_updates: int
    computes: int


class DStarLite:
    """Incremental shortest paths to a fixed goal on a grid whose cells become blocked or free.

    Args:
        obstacles: Boolean ``(H, W)``: the planner's initial map (True blocked).
        start: The robot's ``(row, col)``.
        goal: The goal ``(row, col)``.
        connectivity: 4 (cost 1 per move) or 8 (10 orthogonal, 14 diagonal, no corner cutting).

    Use ``plan()`` once, then per step ``move_to(cell)``, ``update_cells(changes)`` (or
    ``sync(obstacles)`` with the whole map) and ``plan()``.
    """

    def __init__(
        self,
        obstacles: np.ndarray,
        start: tuple[int, int],
        goal: tuple[int, int],
        connectivity: int = 4,
    ) -> None:
        if connectivity not in (4, 8):
            raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
        grid = np.asarray(obstacles, dtype=bool)
        self.height, self.width = grid.shape
        self.diagonal = connectivity == 8
        self.blocked = np.ascontiguousarray(grid).ravel().copy()
        cells = grid.size
        self.goal = self._flat(goal, "goal")
        self.start = self._flat(start, "start")
        self.last = self.start
        self.km = 0
        self.g = np.full(cells, INF, dtype=np.int64)
        self.rhs = np.full(cells, INF, dtype=np.int64)
        self.key1 = np.zeros(cells, dtype=np.int64)
        self.key2 = np.zeros(cells, dtype=np.int64)
        self.in_open = np.zeros(cells, dtype=np.bool_)
        self._heap = np.empty((3, 4 * cells + 16), dtype=np.int64)
        self.size = 0
        self._stamp = np.zeros(cells, dtype=np.int64)
        self._searched = np.empty(cells, dtype=np.int64)
        self._every_cell = np.arange(cells, dtype=np.int64)  # what ``sync`` compares
        self._call = 0
        self._counters = np.zeros(3, dtype=np.int64)  # expansions, key updates, searched count
        self.computes = 0
        self.last_searched = np.zeros((0, 2), dtype=np.int64)
        self.rhs[self.goal] = 0
        self.size, self._heap = _update_vertex(
            self.goal,
            self.g,
            self.rhs,
            self.key1,
            self.key2,
            self.in_open,
            self._heap,
            self.size,
            self.start,
            self.km,
            self.width,
            self.diagonal,
        )

    def _flat(self, cell: tuple[int, int], what: str) -> int:
        r, c = int(cell[0]), int(cell[1])
        if not (0 <= r < self.height and 0 <= c < self.width):
            raise ValueError(f"{what} {cell} is outside the {self.height}x{self.width} map")
        return r * self.width + c

    @property
    def stats(self) -> DStarStats:
        return DStarStats(int(self._counters[0]), int(self._counters[1]), self.computes)

    @property
    def expansions(self) -> int:
        return int(self._counters[0])

    @property
    def key_updates(self) -> int:
        return int(self._counters[1])

    def move_to(self, cell: tuple[int, int]) -> None:
        """The robot is now at ``cell`` (``km`` grows by the move at the next update or plan)."""
        self.start = self._flat(cell, "start")

    def _moved_km(self) -> int:
        # km with the start's move since km last grew added, so that every key in OPEN stays a
        # lower bound of its key from the new start (Koenig and Likhachev, line 36 of Fig. 4).
        if self.start == self.last:
            return self.km
        return self.km + int(_h(self.width, self.last, self.start, self.diagonal))

    def _advance_km(self) -> None:
        self.km, self.last = self._moved_km(), self.start

    def update_cells(self, changes: list[tuple[tuple[int, int], bool]]) -> int:
        """Apply ``(cell, blocked)`` changes; returns how many changed anything."""
        if not changes:
            return 0
        cells = np.array([self._flat(cell, "cell") for cell, _ in changes], dtype=np.int64)
        values = np.array([bool(value) for _, value in changes], dtype=np.bool_)
        return self._apply(cells, values)

    def sync(self, obstacles: np.ndarray) -> int:
        """Make the planner's map equal to ``obstacles`` (Boolean ``(H, W)``) in one compiled
        call; returns how many cells changed."""
        grid = np.asarray(obstacles, dtype=np.bool_)
        if grid.shape != (self.height, self.width):
            raise ValueError(
                f"obstacles has shape {grid.shape}, the planner's map is "
                f"{(self.height, self.width)}"
            )
        # One compiled pass over every cell finds and applies the changes, in index order (no
        # index arrays built here); km grows only if something changed, as in ``_apply``.
        km = self._moved_km()
        applied = self._changes(self._every_cell, grid.ravel(), km)
        if applied:
            self.km, self.last = km, self.start
        return applied

    def _apply(self, cells: np.ndarray, values: np.ndarray) -> int:
        self._advance_km()
        return self._changes(cells, values, self.km)

    def _changes(self, cells: np.ndarray, values: np.ndarray, km: int) -> int:
        applied, self.size, self._heap = _apply_changes(
            self.blocked,
            self.width,
            self.height,
            self.diagonal,
            cells,
            values,
            self.goal,
            self.start,
            km,
            self.g,
            self.rhs,
            self.key1,
            self.key2,
            self.in_open,
            self._heap,
            self.size,
        )
        return int(applied)

    def plan(self) -> float:
        """Bring the search up to date; returns the path cost from the start (``inf`` if none).

        The cells expanded by this call are in ``last_searched``.
        """
        self._advance_km()
        self._call += 1
        self.size, self._heap = _compute(
            self.blocked,
            self.width,
            self.height,
            self.diagonal,
            self.start,
            self.goal,
            self.km,
            self.g,
            self.rhs,
            self.key1,
            self.key2,
            self.in_open,
            self._heap,
            self.size,
            self._stamp,
            self._call,
            self._searched,
            self._counters,
        )
        self.computes += 1
        found = self._searched[: self._counters[2]]
        self.last_searched = np.stack(np.divmod(found, self.width), axis=1)
        return self.cost

    @property
    def cost(self) -> float:
        """``rhs(start)`` in cost units (1 per move, or 10/14 on 8-connected grids)."""
        value = int(self.rhs[self.start])
        return float("inf") if value >= INF else float(value)

    def path(self) -> np.ndarray:
        """Cells from the start to the goal following the current g values (empty if none)."""
        out = np.empty(self.height * self.width + 1, dtype=np.int64)
        length = _extract_path(
            self.blocked, self.width, self.height, self.diagonal, self.start, self.goal, self.g, out
        )
        if length < 0 or self.cost == float("inf"):
            return np.zeros((0, 2), dtype=np.int64)
        return np.stack(np.divmod(out[:length], self.width), axis=1)
