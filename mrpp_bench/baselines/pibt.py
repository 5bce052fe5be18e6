"""PIBT (Okumura et al., AIJ 2022), compiled with numba: one joint step for every robot.

Each step, robots decide in priority order (a robot's priority grows by one every step it is
not on its goal, so a robot kept away from its goal eventually outranks the others). A robot
takes the free candidate cell (its own or a neighbour) closest to its goal by BFS distance; if
that cell holds a robot that has not decided yet, that robot must move first (priority
inheritance, recursively), and if it cannot, the first robot tries its next candidate
(backtracking). No two robots end in one cell and no two swap, so the step is valid under the
world's rules.

This module holds the kernel that both ``pibt`` (online: one step a decision, with the cells
moving obstacles may enter blocked) and ``lacam`` (PIBT as its configuration generator, with
constraints) call. Cells are flat indices ``row * width + col``.

Semantics of finished robots follow the env's ``on_goal``: with ``remove`` a robot on its goal
has left the grid (its cell is free for others); with ``stay`` it is an obstacle for good. The
caller passes only the robots still moving, and marks ``stay`` robots' goals as blocked.
"""

from __future__ import annotations

import numba
import numpy as np

NONE = -1
#: ``pibt_step``'s ``avoid`` when no robot has a cell to avoid.
NO_AVOID = np.empty(0, dtype=np.int64)


def neighbour_table(obstacles: np.ndarray) -> np.ndarray:
    """``int64 (H*W, 4)``: the free 4-neighbours of each cell (up, down, left, right), -1 where
    the neighbour is outside the map or a static obstacle."""
    height, width = obstacles.shape
    table = np.full((height * width, 4), NONE, dtype=np.int64)
    free = ~obstacles
    for k, (dr, dc) in enumerate(((-1, 0), (1, 0), (0, -1), (0, 1))):
        rows, cols = np.nonzero(free)
        rr, cc = rows + dr, cols + dc
        inside = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width)
        ok = inside.copy()
        ok[inside] = free[rr[inside], cc[inside]]
        table[rows[ok] * width + cols[ok], k] = rr[ok] * width + cc[ok]
    return table


def distance_tables(obstacles: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """``int64 (N, H*W)``: BFS distance of every cell to each goal on ``obstacles`` (a large
    number, ``H*W + 1``, where the goal cannot be reached, so such cells sort last)."""
    height, width = obstacles.shape
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    tables = np.empty((len(goals), height * width), dtype=np.int64)
    flat = goals[:, 0] * width + goals[:, 1]
    distance_rows(neighbour_table(obstacles), flat, np.arange(len(goals)), tables)
    return tables


@numba.njit(cache=True, nogil=True)
def distance_rows(nbr: np.ndarray, goals: np.ndarray, rows: np.ndarray, dist: np.ndarray) -> None:
    """Fill ``dist[rows[k]]`` with the BFS distance of every cell to the flat cell ``goals[k]``
    over the neighbour table (``H*W + 1`` where it cannot be reached); compiled, as online
    use (a lifelong robot's new goal) calls it every step."""
    cells = nbr.shape[0]
    unreachable = cells + 1
    queue = np.empty(cells, dtype=np.int64)
    for k in range(goals.shape[0]):
        row = dist[rows[k]]
        row[:] = unreachable
        row[goals[k]] = 0
        queue[0] = goals[k]
        head, tail = 0, 1
        while head < tail:
            u = queue[head]
            head += 1
            d = row[u] + 1
            for a in range(4):
                v = nbr[u, a]
                if v >= 0 and row[v] == unreachable:
                    row[v] = d
                    queue[tail] = v
                    tail += 1


@numba.njit(cache=True, nogil=True)
def _decide(i, now, nxt, occ_now, occ_nxt, rows, dist, nbr, blocked, tie, avoid):
    """PIBT's recursive step for robot ``i``; True if it got a cell other robots allow."""
    here = now[i]
    cand = np.empty(5, dtype=np.int64)
    cand[0] = here
    n = 1
    for k in range(4):
        u = nbr[here, k]
        if u >= 0 and not blocked[u] and (avoid.shape[0] == 0 or u != avoid[i]):
            cand[n] = u
            n += 1
    d = dist[rows[i]]
    # Insertion sort by (distance to the goal, tie key): at most 5 cells.
    for a in range(1, n):
        v = cand[a]
        b = a - 1
        while b >= 0 and (d[cand[b]] > d[v] or (d[cand[b]] == d[v] and tie[cand[b]] > tie[v])):
            cand[b + 1] = cand[b]
            b -= 1
        cand[b + 1] = v
    for a in range(n):
        v = cand[a]
        if occ_nxt[v] != NONE:
            continue
        j = occ_now[v]
        if j != NONE and j != i and nxt[j] == here:
            continue  # a swap with a robot that already moves into this one's cell
        nxt[i] = v
        occ_nxt[v] = i
        if (
            j != NONE
            and j != i
            and nxt[j] == NONE
            and not _decide(j, now, nxt, occ_now, occ_nxt, rows, dist, nbr, blocked, tie, avoid)
        ):
            continue  # j could not move and stays on v: try the next cell
        return True
    nxt[i] = here
    occ_nxt[here] = i
    return False


@numba.njit(cache=True, nogil=True)
def pibt_step(
    now, order, rows, dist, nbr, blocked, tie, forced_who, forced_where, occ_now, occ_nxt, avoid
):
    """One PIBT step for the robots ``0..n-1`` (all of them moving robots).

    Args:
        now: ``(n,)`` current cells.
        order: ``(n,)`` robot indices, highest priority first.
        rows: ``(n,)`` the row of ``dist`` for each robot.
        dist: ``(N, H*W)`` distance tables (``N >= n``).
        nbr: ``(H*W, 4)`` neighbour table.
        blocked: ``(H*W,)`` cells no robot may enter this step (it may stay where it is).
        tie: ``(H*W,)`` tie-break keys (lower first among cells at equal distance).
        forced_who, forced_where: LaCAM's constraints: robot ``forced_who[k]`` must go to
            ``forced_where[k]``, decided before everyone else.
        occ_now, occ_nxt: ``(H*W,)`` scratch arrays filled with -1 (left filled with -1).
        avoid: ``(n,)`` a cell robot ``k`` must not enter this step (-1: none; LaCAM keeps a
            robot off a goal where it would wall others in for good), or ``NO_AVOID``.

    Returns:
        ``(n,)`` next cells, or an empty array if the constraints cannot be met.
    """
    n = now.shape[0]
    nxt = np.full(n, NONE, dtype=np.int64)
    for i in range(n):
        occ_now[now[i]] = i
    ok = True
    for k in range(forced_who.shape[0]):
        i, v = forced_who[k], forced_where[k]
        j = occ_now[v]
        if (
            occ_nxt[v] != NONE
            or (blocked[v] and v != now[i])
            or (avoid.shape[0] > 0 and v == avoid[i])
            or (j != NONE and j != i and nxt[j] == now[i])
        ):
            ok = False
            break
        nxt[i] = v
        occ_nxt[v] = i
    if ok:
        for k in range(n):
            i = order[k]
            if nxt[i] == NONE:
                _decide(i, now, nxt, occ_now, occ_nxt, rows, dist, nbr, blocked, tie, avoid)
        # A robot made to stay by a failed push may land on a cell a constraint took.
        for i in range(n):
            occ_nxt[nxt[i]] = NONE
        for i in range(n):
            v = nxt[i]
            if occ_nxt[v] != NONE:
                ok = False
            occ_nxt[v] = i
        if ok:
            for i in range(n):
                j = occ_now[nxt[i]]
                if j != NONE and j != i and nxt[j] == now[i]:
                    ok = False
    for i in range(n):
        occ_now[now[i]] = NONE
        if nxt[i] != NONE:
            occ_nxt[nxt[i]] = NONE
    if not ok:
        return np.empty(0, dtype=np.int64)
    return nxt


def step_order(priorities: np.ndarray) -> np.ndarray:
    """Robot indices by decreasing priority (stable: lower index first on ties)."""
    return np.argsort(-priorities, kind="stable").astype(np.int64)


def update_priorities(priorities: np.ndarray, at_goal: np.ndarray) -> np.ndarray:
    """PIBT's rule: +1 for every robot not on its goal, back to its fractional part on it."""
    return np.where(at_goal, priorities - np.floor(priorities), priorities + 1.0)


def initial_priorities(dist_to_goal: np.ndarray) -> np.ndarray:
    """Fractional starting priorities in ``[0, 1)``: robots farther from their goals first."""
    n = len(dist_to_goal)
    far = np.asarray(dist_to_goal, dtype=np.float64)
    return far / (far.max() + 1.0) if n and far.max() > 0 else np.zeros(n)
