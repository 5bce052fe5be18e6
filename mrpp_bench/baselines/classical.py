"""Classical MAPF solvers, compiled whole with numba: LaCAM (Okumura, AAAI 2023) and one-shot
PIBT (Okumura et al., AIJ 2022) for the field's rule (``on_goal="nothing"``).

Under classical MAPF a robot on its goal stays a live agent: it may be pushed off its goal and
come back, and an instance is solved when every robot stands on its goal at once. That is the
setting LaCAM was designed for, so the search here is LaCAM as published, with no rule of the
stricter parking variant (``mrpp_bench.baselines.lacam`` keeps those for ``on_goal="stay"``):

- The search runs over joint configurations (one cell per robot), depth first. Each node keeps
  a queue of constraints ("robot i goes to cell v", one more robot per level, in the node's
  priority order, each robot's cells in a random order); every visit pops one and asks PIBT for
  a configuration that meets it. The first visit has no constraint, so LaCAM follows PIBT where
  PIBT succeeds; where PIBT loops, the constraints eventually enumerate every successor, which
  makes the search complete: it finds a plan whenever one exists, given the budget, and proves
  there is none when it runs out of configurations. A configuration met again is pushed back
  on the stack (its remaining constraints lead elsewhere).
- PIBT: robots decide in priority order (a robot's priority grows by one each step it is off
  its goal and drops to its fractional part on it); each takes the free neighbour (or its own
  cell) closest to its goal by breadth-first distance, random ties; a robot in the way is asked
  to move first (priority inheritance) and the asker tries its next cell if it cannot. With
  ``swap`` (on by default), a robot that must pass another head-on in a corridor (the other
  one's goal lies behind it, nowhere to step aside) reverses its preference and pulls the other
  after it: the swap operation of LaCAM3 (Okumura, AAMAS 2024), which solves corridor
  instances that plain PIBT needs thousands of search nodes for.

Everything (the distance tables, PIBT, the constraint trees, the explored-configuration hash
table) runs in one compiled call; Python sees only the plan. Cells are flat indices
``row * width + col``; plans come back as ``(T+1, N, 2)`` cells.

Online play, where robots never leave the grid (classical MAPF and lifelong ids), uses the same
PIBT step: ``OnlinePIBT`` (the ``pibt`` method there, and the executor of ``prioritized`` and
``windowed`` plans on lifelong ids: no robot ever runs into another) and ``GuidedPIBT``
(``guided_pibt``: traffic-aware guide paths). ``lacam_star_classical`` is LaCAM* for the exact
sum of costs, in Python over the compiled PIBT step of ``mrpp_bench.baselines.pibt``.
"""

from __future__ import annotations

import heapq
import time
from collections import deque

import numba
import numpy as np

from mrpp_bench.baselines.lacam import MAPFPlan
from mrpp_bench.baselines.pibt import (
    NO_AVOID,
    distance_rows,
    distance_tables,
    initial_priorities,
    neighbour_table,
    pibt_step,
    step_order,
    update_priorities,
)

NONE = -1
#: How often a configuration met again sends LaCAM back to its start instead (LaCAM2's and
#: lacam3's default).
RESTART_RATE = 0.001
#: What ``_search`` returns in its status.
SOLVED, NO_PLAN, OUT_OF_BUDGET, OUT_OF_TIME = 0, 1, 2, 3


def _distances32(nbr: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """``int32 (N, cells)``: BFS distance to each goal (``cells + 1`` where unreachable):
    ``pibt.distance_rows`` into half the memory of its ``int64`` tables (1000 robots on a
    256x256 map: 262 MB)."""
    dist = np.empty((len(goals), nbr.shape[0]), dtype=np.int32)
    distance_rows(nbr, np.asarray(goals, dtype=np.int64), np.arange(len(goals)), dist)
    return dist


@numba.njit(cache=True, nogil=True)
def _pullable(v, v_pusher, nbr, deg, occ_now, goal):  # pragma: no cover (compiled)
    """Neighbours of ``v`` a robot could be pulled to (not ``v_pusher``, not a dead end held by
    a robot on its own goal), and the last of them: ``(count, cell)``."""
    n = deg[v]
    last = NONE
    for a in range(4):
        u = nbr[v, a]
        if u < 0:
            continue
        r = occ_now[u]
        if u == v_pusher or (deg[u] == 1 and r != NONE and goal[r] == u):
            n -= 1
        else:
            last = u
    return n, last


@numba.njit(cache=True, nogil=True)
def _swap_required(
    pusher, puller, v_pusher, v_puller, dist, nbr, deg, occ_now, goal
):  # pragma: no cover
    """Whether ``pusher`` (at ``v_pusher``) and ``puller`` (at ``v_puller``) must trade places
    to progress: down the corridor ahead of the pusher there is no room to step aside, and both
    want to go where the other is."""
    cells = nbr.shape[0]
    for _ in range(cells):
        if dist[pusher, v_puller] >= dist[pusher, v_pusher]:
            break
        n, nxt = _pullable(v_puller, v_pusher, nbr, deg, occ_now, goal)
        if n >= 2:
            return False  # room to step aside: no swap needed
        if n <= 0:
            break
        v_pusher, v_puller = v_puller, nxt
    return dist[puller, v_pusher] < dist[puller, v_puller] and (
        dist[pusher, v_pusher] == 0 or dist[pusher, v_puller] < dist[pusher, v_pusher]
    )


@numba.njit(cache=True, nogil=True)
def _swap_possible(v_pusher, v_puller, nbr, deg, occ_now, goal):  # pragma: no cover (compiled)
    """Whether pulling back from ``v_puller`` (away from ``v_pusher``) reaches a cell with room
    to let the other pass."""
    origin = v_pusher
    for _ in range(nbr.shape[0]):
        if v_puller == origin:
            return False
        n, nxt = _pullable(v_puller, v_pusher, nbr, deg, occ_now, goal)
        if n >= 2:
            return True
        if n <= 0:
            return False
        v_pusher, v_puller = v_puller, nxt
    return False


@numba.njit(cache=True, nogil=True)
def _swap_partner(i, best, now, nxt, occ_now, dist, nbr, deg, goal):  # pragma: no cover
    """The robot ``i`` should swap with (LaCAM3's swap), or -1."""
    here = now[i]
    if best == here:
        return NONE
    j = occ_now[best]
    if (
        j != NONE
        and nxt[j] == NONE
        and _swap_required(i, j, here, best, dist, nbr, deg, occ_now, goal)
        and _swap_possible(best, here, nbr, deg, occ_now, goal)
    ):
        return j
    # Clearing the way for a robot behind (as push and swap does).
    for a in range(4):
        u = nbr[here, a]
        if u < 0:
            continue
        k = occ_now[u]
        if k == NONE or u == best:
            continue
        if _swap_required(k, i, here, best, dist, nbr, deg, occ_now, goal) and _swap_possible(
            best, here, nbr, deg, occ_now, goal
        ):
            return k
    return NONE


@numba.njit(cache=True, nogil=True)
def _pibt(
    i, now, nxt, occ_now, occ_nxt, dist, nbr, deg, goal, cand, key, swap, cells
):  # pragma: no cover
    """PIBT's recursive step for robot ``i``: True if it got a cell the others allow.

    ``cells`` holds the per-cell flags of online play (``_CellFlags``): ``blocked`` cells are
    never entered (a moving obstacle's cell, or one it enters next); ``risky`` ones may be
    entered by a robot that a moving obstacle might stop there, so nobody follows it into the
    cell it leaves (``held``); ``tie`` keys break ties between cells at equal distance
    (LaCAM draws them at random instead: an empty ``tie``); ``stay_cost[i]`` is added to
    the key of robot ``i``'s own cell (online play: a robot kept waiting off its goal comes to
    prefer stepping aside, which frees what waits on it; empty for LaCAM); ``want[i] >= 0`` is
    a cell robot ``i`` takes before any other (a planner's next cell, with PIBT as its
    executor; empty: none)."""
    blocked, risky, held, tie, stay_cost, want = cells
    here = now[i]
    c = cand[i]
    k = key[i]
    n = 0
    for a in range(4):
        u = nbr[here, a]
        if u >= 0 and not blocked[u]:
            c[n] = u
            n += 1
    c[n] = here
    n += 1
    d = dist[i]
    for a in range(n):
        k[a] = d[c[a]] + (tie[c[a]] if tie.shape[0] else np.random.random())
    if stay_cost.shape[0]:
        k[n - 1] += stay_cost[i]  # the last candidate is its own cell
    if want.shape[0] and want[i] >= 0:
        for a in range(n):
            if c[a] == want[i]:
                k[a] = -1.0
    for a in range(1, n):  # insertion sort by key: at most 5 cells
        v, kv = c[a], k[a]
        b = a - 1
        while b >= 0 and k[b] > kv:
            c[b + 1], k[b + 1] = c[b], k[b]
            b -= 1
        c[b + 1], k[b + 1] = v, kv
    partner = NONE
    if swap:
        partner = _swap_partner(i, c[0], now, nxt, occ_now, dist, nbr, deg, goal)
        if partner != NONE:
            for a in range(n // 2):
                c[a], c[n - 1 - a] = c[n - 1 - a], c[a]
    for a in range(n):
        u = c[a]
        if occ_nxt[u] != NONE or (held[u] and u != here):
            continue
        j = occ_now[u]
        if j != NONE and j != i and nxt[j] == here:
            continue  # it would swap with a robot that moves into this one's cell
        occ_nxt[u] = i
        nxt[i] = u
        if j != NONE and j != i and nxt[j] == NONE:
            if not _pibt(
                j, now, nxt, occ_now, occ_nxt, dist, nbr, deg, goal, cand, key, swap, cells
            ):
                continue  # j stays on u (it holds u now)
            if held[u]:
                occ_nxt[u] = NONE  # j moves where an obstacle may stop it: keep off its cell
                nxt[i] = NONE
                continue
        if risky[u] and u != here:
            held[here] = True  # a moving obstacle may stop this robot: nobody follows it
        if (
            swap
            and a == 0
            and partner != NONE
            and nxt[partner] == NONE
            and occ_nxt[here] == NONE
            and not held[here]
        ):
            nxt[partner] = here  # pull the partner into the cell this robot leaves
            occ_nxt[here] = partner
            if risky[here]:
                held[now[partner]] = True
        return True
    occ_nxt[here] = i
    nxt[i] = here
    return False


@numba.njit(cache=True, nogil=True)
def _configure(
    cfg,
    order,
    cw,
    cv,
    nc,
    nxt,
    occ_now,
    occ_nxt,
    dist,
    nbr,
    deg,
    goal,
    cand,
    key,
    swap,
    cells,
    strict,
):  # pragma: no cover
    """The configuration after ``cfg`` (into ``nxt``) meeting the constraints ``cw[k] -> cv[k]``
    (``k < nc``), PIBT for the rest in ``order``; False if there is none this way (``strict``,
    LaCAM's search: a robot PIBT cannot move fails it; else that robot stays). A configuration
    with a shared cell or a swap is never returned (checked at the end)."""
    n = cfg.shape[0]
    held = cells[2]
    for i in range(n):
        nxt[i] = NONE
        occ_now[cfg[i]] = i
    ok = True
    for k in range(nc):
        i, v = cw[k], cv[k]
        j = occ_now[v]
        if occ_nxt[v] != NONE or (j != NONE and j != i and nxt[j] == cfg[i]):
            ok = False
            break
        nxt[i] = v
        occ_nxt[v] = i
    if ok:
        for k in range(n):
            # int64 as in the recursion (one specialisation: numba's cache cannot load two
            # that call each other)
            i = np.int64(order[k])
            if (
                nxt[i] == NONE
                and not _pibt(
                    i, cfg, nxt, occ_now, occ_nxt, dist, nbr, deg, goal, cand, key, swap, cells
                )
                and strict
            ):
                ok = False
                break
    if ok:  # the safety net: every cell claimed once, no swaps, nobody follows a held robot
        for i in range(n):
            if occ_nxt[nxt[i]] != i:
                ok = False
                break
            j = occ_now[nxt[i]]
            if j != NONE and j != i and (nxt[j] == cfg[i] or held[nxt[i]]):
                ok = False
                break
    for i in range(n):
        occ_now[cfg[i]] = NONE
        held[cfg[i]] = False
        if nxt[i] != NONE:
            occ_nxt[nxt[i]] = NONE
    return ok


@numba.njit(cache=True, nogil=True)
def _no_flags(cells):  # pragma: no cover (compiled)
    """``(blocked, risky, held, tie)`` for a search on the static map: nothing blocked or
    risky, LaCAM's random ties."""
    return (
        np.zeros(cells, dtype=np.bool_),
        np.zeros(cells, dtype=np.bool_),
        np.zeros(cells, dtype=np.bool_),
        np.empty(0, dtype=np.float64),
        np.empty(0, dtype=np.float64),
        np.empty(0, dtype=np.int64),
    )


@numba.njit(cache=True, nogil=True)
def _hash(cfg):  # pragma: no cover (compiled)
    h = 1469598103934665603
    for v in cfg:
        h = (h ^ v) * 1099511628211
    return h


# The monotonic clock from the C library, by name (so cached kernels stay valid in every
# process: numba's objmode and ctypes pointers do not survive its cache).
_clock_gettime = numba.types.ExternalFunction(
    "clock_gettime",
    numba.types.int32(numba.types.int32, numba.types.CPointer(numba.types.int64)),
)
_MONOTONIC = time.CLOCK_MONOTONIC


def monotonic() -> float:
    """The clock the kernels' deadlines are on (seconds)."""
    return time.clock_gettime(_MONOTONIC)


@numba.njit(cache=True, nogil=True)
def _now():  # pragma: no cover (compiled)
    buf = np.zeros(2, dtype=np.int64)  # struct timespec: seconds, nanoseconds
    _clock_gettime(_MONOTONIC, buf.ctypes)
    return buf[0] + buf[1] * 1e-9


@numba.njit(cache=True, nogil=True)
def _order(prio):  # pragma: no cover (compiled)
    return np.argsort(-prio, kind="mergesort").astype(np.int32)


@numba.njit(cache=True, nogil=True)
def _scratch(nbr, n):  # pragma: no cover (compiled)
    """Work arrays of the searches: free-neighbour counts, occupancy now and next, next cells,
    candidate cells and keys of each robot."""
    cells = nbr.shape[0]
    deg = np.zeros(cells, dtype=np.int64)
    for u in range(cells):
        for a in range(4):
            if nbr[u, a] >= 0:
                deg[u] += 1
    occ_now = np.full(cells, NONE, dtype=np.int64)
    occ_nxt = np.full(cells, NONE, dtype=np.int64)
    nxt = np.full(n, NONE, dtype=np.int64)
    cand = np.empty((n, 5), dtype=np.int64)
    key = np.empty((n, 5), dtype=np.float64)
    return deg, occ_now, occ_nxt, nxt, cand, key


@numba.njit(cache=True, nogil=True)
def _search(nbr, start, goal, dist, max_iterations, deadline, seed, swap):  # pragma: no cover
    """LaCAM's search. Returns ``(status, configs (T+1, N) of the plan, nodes, iterations)``."""
    np.random.seed(seed)
    n = start.shape[0]
    cells = nbr.shape[0]
    deg, occ_now, occ_nxt, nxt, cand, key = _scratch(nbr, n)
    cw = np.empty(n, dtype=np.int64)
    cv = np.empty(n, dtype=np.int64)
    options = np.empty(5, dtype=np.int64)
    flags = _no_flags(cells)

    cap = 256
    h_cfg = np.empty((cap, n), dtype=np.int32)
    h_prio = np.empty((cap, n), dtype=np.float32)
    h_order = np.empty((cap, n), dtype=np.int32)
    h_parent = np.empty(cap, dtype=np.int64)
    h_head = np.empty(cap, dtype=np.int64)
    h_tail = np.empty(cap, dtype=np.int64)
    h_goal = np.empty(cap, dtype=np.bool_)
    l_cap = 1024
    l_who = np.empty(l_cap, dtype=np.int32)
    l_where = np.empty(l_cap, dtype=np.int32)
    l_parent = np.empty(l_cap, dtype=np.int64)
    l_depth = np.empty(l_cap, dtype=np.int32)
    l_next = np.empty(l_cap, dtype=np.int64)
    table_size = 1024
    table = np.full(table_size, NONE, dtype=np.int64)

    # The root: the starts, PIBT's initial priorities (farther from the goal first).
    far = 0
    for i in range(n):
        far = max(far, dist[i, start[i]])
    for i in range(n):
        h_cfg[0, i] = start[i]
        h_prio[0, i] = dist[i, start[i]] / (far + 1.0)
    h_order[0] = _order(h_prio[0])
    at = True
    for i in range(n):
        if start[i] != goal[i]:
            at = False
    h_goal[0] = at
    h_parent[0] = NONE
    l_who[0], l_where[0], l_parent[0], l_depth[0], l_next[0] = -1, -1, NONE, 0, NONE
    h_head[0], h_tail[0] = 0, 0
    nodes, lows = 1, 1
    table[_hash(h_cfg[0]) & (table_size - 1)] = 0
    stack = np.empty(1024, dtype=np.int64)
    stack[0] = 0
    sp = 1
    status = NO_PLAN
    found = NONE
    iterations = 0
    while sp > 0:
        iterations += 1
        if iterations > max_iterations:
            status = OUT_OF_BUDGET
            break
        if (iterations & 31) == 0 and _now() > deadline:
            status = OUT_OF_TIME
            break
        h = stack[sp - 1]
        if h_goal[h]:
            status = SOLVED
            found = h
            break
        low = h_head[h]
        if low == NONE:
            sp -= 1
            continue
        h_head[h] = l_next[low]
        if h_head[h] == NONE:
            h_tail[h] = NONE
        depth = l_depth[low]
        if depth < n:
            # Queue the children: one more robot constrained, to each of its cells.
            i = h_order[h, depth]
            here = h_cfg[h, i]
            m = 0
            options[m] = here
            m += 1
            for a in range(4):
                if nbr[here, a] >= 0:
                    options[m] = nbr[here, a]
                    m += 1
            for a in range(m - 1, 0, -1):  # Fisher-Yates
                b = np.random.randint(0, a + 1)
                options[a], options[b] = options[b], options[a]
            if lows + m > l_cap:
                l_cap *= 2
                l_who = _grow1(l_who, l_cap)
                l_where = _grow1(l_where, l_cap)
                l_parent = _grow1(l_parent, l_cap)
                l_depth = _grow1(l_depth, l_cap)
                l_next = _grow1(l_next, l_cap)
            for a in range(m):
                c = lows
                lows += 1
                l_who[c], l_where[c], l_parent[c], l_depth[c] = i, options[a], low, depth + 1
                l_next[c] = NONE
                if h_head[h] == NONE:
                    h_head[h] = c
                else:
                    l_next[h_tail[h]] = c
                h_tail[h] = c
        # The constraints of this low-level node, from its ancestors.
        nc = 0
        c = low
        while l_depth[c] > 0:
            cw[nc], cv[nc] = l_who[c], l_where[c]
            nc += 1
            c = l_parent[c]
        cfg = h_cfg[h]
        if not _configure(
            cfg,
            h_order[h],
            cw,
            cv,
            nc,
            nxt,
            occ_now,
            occ_nxt,
            dist,
            nbr,
            deg,
            goal,
            cand,
            key,
            swap,
            flags,
            True,
        ):
            continue
        # Known configuration?
        hv = _hash(nxt)
        slot = hv & (table_size - 1)
        known = NONE
        while table[slot] != NONE:
            other = table[slot]
            same = True
            for i in range(n):
                if h_cfg[other, i] != nxt[i]:
                    same = False
                    break
            if same:
                known = other
                break
            slot = (slot + 1) & (table_size - 1)
        if sp + 1 > stack.shape[0]:
            stack = _grow1(stack, 2 * stack.shape[0])
        if known != NONE:
            # Revisit it (its remaining constraints lead elsewhere), or now and then the start
            # instead: LaCAM2's random restart, which pulls the search out of a region where
            # an unlucky tie-breaking sent it (without it, one seed in ~60 of the Dense ids'
            # instances searched for minutes where another solves at once).
            stack[sp] = 0 if np.random.random() < RESTART_RATE else known
            sp += 1
            continue
        if nodes + 1 > cap:
            cap *= 2
            h_cfg = _grow2(h_cfg, cap)
            h_prio = _grow2(h_prio, cap)
            h_order = _grow2(h_order, cap)
            h_parent = _grow1(h_parent, cap)
            h_head = _grow1(h_head, cap)
            h_tail = _grow1(h_tail, cap)
            h_goal = _grow1(h_goal, cap)
        new = nodes
        nodes += 1
        at = True
        for i in range(n):
            v = nxt[i]
            h_cfg[new, i] = v
            p = h_prio[h, i]
            if v != goal[i]:
                at = False
                h_prio[new, i] = p + 1.0
            else:
                h_prio[new, i] = p - np.floor(p)
        h_order[new] = _order(h_prio[new])
        h_goal[new] = at
        h_parent[new] = h
        if lows + 1 > l_cap:
            l_cap *= 2
            l_who = _grow1(l_who, l_cap)
            l_where = _grow1(l_where, l_cap)
            l_parent = _grow1(l_parent, l_cap)
            l_depth = _grow1(l_depth, l_cap)
            l_next = _grow1(l_next, l_cap)
        l_who[lows], l_where[lows], l_parent[lows], l_depth[lows] = -1, -1, NONE, 0
        l_next[lows] = NONE
        h_head[new], h_tail[new] = lows, lows
        lows += 1
        if 2 * nodes > table_size:  # keep the table at most half full
            table_size *= 2
            table = np.full(table_size, NONE, dtype=np.int64)
            for k in range(nodes):
                s = _hash(h_cfg[k]) & (table_size - 1)
                while table[s] != NONE:
                    s = (s + 1) & (table_size - 1)
                table[s] = k
        else:
            table[slot] = new
        stack[sp] = new
        sp += 1
    if found == NONE:
        return status, np.empty((0, n), dtype=np.int32), nodes, iterations
    length = 0
    k = found
    while k != NONE:
        length += 1
        k = h_parent[k]
    plan = np.empty((length, n), dtype=np.int32)
    k = found
    for t in range(length - 1, -1, -1):
        plan[t] = h_cfg[k]
        k = h_parent[k]
    return status, plan, nodes, iterations


@numba.njit(cache=True, nogil=True)
def _grow1(a, size):  # pragma: no cover (compiled)
    out = np.empty(size, dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@numba.njit(cache=True, nogil=True)
def _grow2(a, size):  # pragma: no cover (compiled)
    out = np.empty((size, a.shape[1]), dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@numba.njit(cache=True, nogil=True)
def _pibt_run(nbr, start, goal, dist, max_steps, deadline, seed, swap):  # pragma: no cover
    """PIBT alone, step after step from the starts until every robot stands on its goal or
    ``max_steps`` pass: ``(status, configs (T+1, N))``."""
    np.random.seed(seed)
    n = start.shape[0]
    cells = nbr.shape[0]
    deg, occ_now, occ_nxt, nxt, cand, key = _scratch(nbr, n)
    none = np.empty(0, dtype=np.int64)
    flags = _no_flags(cells)
    plan = np.empty((max_steps + 1, n), dtype=np.int32)
    prio = np.empty(n, dtype=np.float32)
    far = 0
    for i in range(n):
        far = max(far, dist[i, start[i]])
    for i in range(n):
        plan[0, i] = start[i]
        prio[i] = dist[i, start[i]] / (far + 1.0)
    for t in range(max_steps + 1):
        done = True
        for i in range(n):
            if plan[t, i] != goal[i]:
                done = False
                break
        if done:
            return SOLVED, plan[: t + 1].copy()
        if t == max_steps:
            break
        if (t & 15) == 15 and _now() > deadline:
            return OUT_OF_TIME, np.empty((0, n), dtype=np.int32)
        cfg = plan[t]
        if not _configure(
            cfg,
            _order(prio),
            none,
            none,
            0,
            nxt,
            occ_now,
            occ_nxt,
            dist,
            nbr,
            deg,
            goal,
            cand,
            key,
            swap,
            flags,
            False,
        ):
            return NO_PLAN, np.empty((0, n), dtype=np.int32)
        for i in range(n):
            plan[t + 1, i] = nxt[i]
            if nxt[i] != goal[i]:
                prio[i] += 1.0
            else:
                prio[i] -= np.floor(prio[i])
    return OUT_OF_BUDGET, np.empty((0, n), dtype=np.int32)


_WARM = []


def warm_kernels() -> None:
    """Compile (or load from numba's cache) the kernels on a one-robot instance, once per
    process, so that a first call's time limit does not pay for compiling."""
    if not _WARM:
        nbr = neighbour_table(np.zeros((1, 2), dtype=bool))
        one = np.array([0], dtype=np.int64)
        dist = _distances32(nbr, one + 1)
        _search(nbr, one, one + 1, dist, 100, np.inf, 0, True)
        _pibt_run(nbr, one, one + 1, dist, 10, np.inf, 0, True)
        _WARM.append(True)


def _flat(cells: np.ndarray, width: int) -> np.ndarray:
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    return cells[:, 0] * width + cells[:, 1]


def _check_instance(obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray) -> None:
    """``ValueError`` for an instance no solver can take (shared or blocked cells)."""
    for name, cells in (("starts", starts), ("goals", goals)):
        if len({tuple(c) for c in cells.tolist()}) != len(cells):
            raise ValueError(f"two robots share a cell in {name}: give every robot its own")
        if len(cells) and (
            (cells < 0).any()
            or (cells[:, 0] >= obstacles.shape[0]).any()
            or (cells[:, 1] >= obstacles.shape[1]).any()
            or obstacles[cells[:, 0], cells[:, 1]].any()
        ):
            raise ValueError(f"{name} hold a cell outside the map or on an obstacle")


def _result(status, configs, width, nodes, begin, what) -> MAPFPlan:
    runtime = time.perf_counter() - begin
    if status == SOLVED:
        paths = np.stack(np.divmod(configs.astype(np.int64), width), axis=2)
        return MAPFPlan(paths, True, int(nodes), runtime)
    n = configs.shape[1]
    reason = {
        NO_PLAN: "the search space is exhausted: no plan exists"
        if what == "lacam"
        else "PIBT found no step",
        OUT_OF_BUDGET: f"no plan within the {what} budget",
        OUT_OF_TIME: "no plan within the time limit",
    }[int(status)]
    return MAPFPlan(np.zeros((0, n, 2), dtype=np.int64), False, int(nodes), runtime, reason)


def unreachable_goal(obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray) -> int:
    """The first robot whose goal cannot be reached from its start, or -1."""
    width = obstacles.shape[1]
    dist = _distances32(neighbour_table(obstacles), _flat(goals, width))
    start = _flat(starts, width)
    far = dist[np.arange(len(start)), start] > obstacles.size
    return int(np.argmax(far)) if far.any() else -1


def lacam_classical(
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    max_iterations: int = 10_000_000,
    time_limit: float = 30.0,
    seed: int = 0,
    swap: bool = True,
) -> MAPFPlan:
    """Solve a classical MAPF instance with compiled LaCAM (first solution).

    Args:
        obstacles: ``bool (H, W)`` static obstacles.
        starts, goals: ``int64 (N, 2)`` cells ``(row, col)``; starts distinct, goals distinct.
        max_iterations: Search steps (each pops one constraint and calls PIBT once) before
            giving up; deterministic, unlike ``time_limit``.
        time_limit: Wall-clock seconds before giving up (distance tables included).
        seed: Tie-breaking and the order of constraints.
        swap: LaCAM3's swap operation in PIBT (see the module docstring).

    Returns:
        The plan (``paths (T+1, N, 2)``, ``paths[0]`` the starts, ``paths[-1]`` the goals);
        ``solved`` False with a ``reason`` (and empty paths) when the budget ran out or the
        search proved that no plan exists.
    """
    warm_kernels()
    begin = time.perf_counter()
    obstacles = np.ascontiguousarray(obstacles, dtype=bool)
    starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    _check_instance(obstacles, starts, goals)
    width = obstacles.shape[1]
    nbr = neighbour_table(obstacles)
    goal = _flat(goals, width)
    start = _flat(starts, width)
    dist = _distances32(nbr, goal)
    n = len(start)
    if n and (dist[np.arange(n), start] > obstacles.size).any():
        robot = unreachable_goal(obstacles, starts, goals)
        reason = f"robot {robot} cannot reach its goal: no plan exists"
        return MAPFPlan(np.zeros((0, n, 2), dtype=np.int64), False, 0, 0.0, reason)
    status, configs, nodes, _ = _search(
        nbr,
        start,
        goal,
        dist,
        max_iterations,
        monotonic() + time_limit - (time.perf_counter() - begin),
        seed,
        swap,
    )
    return _result(status, configs, width, nodes, begin, "lacam")


def pibt_classical(
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    max_steps: int = 1000,
    time_limit: float = 30.0,
    seed: int = 0,
    swap: bool = True,
) -> MAPFPlan:
    """One-shot PIBT: step every robot with PIBT until all stand on their goals at once (then
    the plan), or ``max_steps`` pass (unsolved). Incomplete, but often the fastest plan."""
    warm_kernels()
    begin = time.perf_counter()
    obstacles = np.ascontiguousarray(obstacles, dtype=bool)
    starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    _check_instance(obstacles, starts, goals)
    width = obstacles.shape[1]
    nbr = neighbour_table(obstacles)
    goal = _flat(goals, width)
    dist = _distances32(nbr, goal)
    status, configs = _pibt_run(
        nbr,
        _flat(starts, width),
        goal,
        dist,
        max_steps,
        monotonic() + time_limit - (time.perf_counter() - begin),
        seed,
        swap,
    )
    return _result(status, configs, width, len(configs), begin, "pibt")


class _StarNode:
    """A LaCAM* node of the classical search: a configuration and the robots settled on their
    goals (see ``lacam_star_classical``)."""

    __slots__ = (
        "config",
        "cost",
        "h",
        "neighbours",
        "order",
        "parent",
        "priorities",
        "settled",
        "tree",
    )

    def __init__(self, config, settled, parent, priorities, order, cost, h):
        self.config = config
        self.settled = settled
        self.parent = parent
        self.priorities = priorities
        self.order = order  # unsettled robots, highest priority first
        self.tree: deque = deque([((), (), ())])
        self.cost = cost
        self.h = h
        self.neighbours: dict[int, tuple[_StarNode, int]] = {}


def lacam_star_classical(
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    max_iterations: int = 200_000,
    time_limit: float = 30.0,
    seed: int = 0,
) -> MAPFPlan:
    """LaCAM* (Okumura, IJCAI 2023) for the sum of costs of classical MAPF, exactly.

    A robot's cost is the time it reaches its goal for good, which a configuration alone does
    not tell (a robot on its goal may still have to leave). So a node is a configuration plus
    the set of robots *settled*: on their goals and never to move again. A robot may be
    settled on any step that ends on its goal (a constraint choice beside "go to the goal and
    stay free"); a step costs one per robot not settled, except a robot that was on its goal
    already and settles while staying there (it settled at the step's start: so a robot that
    never leaves the goal it starts on costs 0). Once every robot stands on its goal the plan
    ends, the unsettled robots settling then. Every plan's settling times are in this
    space, so LaCAM*'s search over it (lazy constraints, an edge for every configuration met
    again, costs lowered through it by a Dijkstra pass, nodes that cannot beat the best plan
    dropped) returns the optimal sum of costs when it runs out of nodes (``optimal`` True).
    The state space is larger than LaCAM's by the settled sets: for small instances.

    Args:
        obstacles, starts, goals: As ``lacam_classical``.
        max_iterations: Search steps (one PIBT call each) before returning the best plan.
        time_limit: Wall-clock seconds, likewise.
        seed: Tie-breaking and the order of constraints.
    """
    begin = time.perf_counter()
    obstacles = np.ascontiguousarray(obstacles, dtype=bool)
    starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    _check_instance(obstacles, starts, goals)
    n = len(starts)
    width, cells = obstacles.shape[1], obstacles.size
    nbr = neighbour_table(obstacles)
    goal, start = _flat(goals, width), _flat(starts, width)
    dist = distance_tables(obstacles, goals)
    empty = np.zeros((0, n, 2), dtype=np.int64)
    if n and (dist[np.arange(n), start] > cells).any():
        robot = unreachable_goal(obstacles, starts, goals)
        reason = f"robot {robot} cannot reach its goal: no plan exists"
        return MAPFPlan(empty, False, 0, 0.0, reason)
    rng = np.random.default_rng(seed)
    tie = rng.random(cells)
    occ_now = np.full(cells, -1, dtype=np.int64)
    occ_nxt = np.full(cells, -1, dtype=np.int64)
    robots = np.arange(n)

    def make(config, settled, parent, priorities, cost) -> _StarNode:
        free = np.flatnonzero(~settled)
        order = free[step_order(priorities[free])]
        h = int(dist[free, config[free]].sum())
        return _StarNode(config, settled, parent, priorities, order, cost, h)

    def key(config, settled) -> bytes:
        return config.tobytes() + settled.tobytes()

    root = make(start, np.zeros(n, dtype=bool), None, initial_priorities(dist[robots, start]), 0)
    explored = {key(root.config, root.settled): root}
    stack = [root]
    best: _StarNode | None = None
    generated, steps = 1, 0
    exhausted = True
    while stack:
        steps += 1
        if steps > max_iterations or time.perf_counter() - begin > time_limit:
            exhausted = False
            break
        node = stack[-1]
        if (node.config == goal).all() and (best is None or node.cost < best.cost):
            best = node
        if best is not None and node.cost + node.h >= best.cost:
            stack.pop()  # cannot lead to a cheaper plan (a goal node itself included)
            continue
        if not node.tree:
            stack.pop()
            continue
        who, where, settle = node.tree.popleft()
        depth = len(who)
        if depth < len(node.order):
            i = int(node.order[depth])
            here = int(node.config[i])
            options = [(here, False)] + [(int(u), False) for u in nbr[here] if u >= 0]
            options += [(cell, True) for cell, _ in options if cell == goal[i]]
            for k in rng.permutation(len(options)).tolist():
                cell, flag = options[k]
                node.tree.append(((*who, i), (*where, cell), (*settle, flag)))
        successor = _star_successor(
            node, who, where, nbr, dist, goal, tie, occ_now, occ_nxt, obstacles
        )
        if successor is None:
            continue
        settled = node.settled.copy()
        settled[[i for i, flag in zip(who, settle, strict=True) if flag]] = True
        # One per robot not settled, but those settled while staying on their goals.
        stayed = sum(
            1
            for i, cell, flag in zip(who, where, settle, strict=True)
            if flag and cell == node.config[i]
        )
        step = len(node.order) - stayed
        found = explored.get(key(successor, settled))
        if found is not None:
            known = node.neighbours.get(id(found))
            if known is None or step < known[1]:
                node.neighbours[id(found)] = (found, step)
                _lower_costs(node, stack, best)
            stack.append(found)
            continue
        at_goal = successor == goal
        child = make(
            successor,
            settled,
            node,
            update_priorities(node.priorities, at_goal),
            node.cost + step,
        )
        node.neighbours[id(child)] = (child, step)
        explored[key(successor, settled)] = child
        stack.append(child)
        generated += 1
    runtime = time.perf_counter() - begin
    if best is None:
        reason = (
            "the search space is exhausted: no plan exists"
            if exhausted
            else "no plan within the budget"
        )
        return MAPFPlan(empty, False, generated, runtime, reason)
    configs = []
    walk: _StarNode | None = best
    while walk is not None:
        configs.append(walk.config)
        walk = walk.parent
    flat = np.stack(configs[::-1])
    paths = np.stack(np.divmod(flat, width), axis=2).astype(np.int64)
    return MAPFPlan(paths, True, generated, runtime, optimal=exhausted)


def _star_successor(node, who, where, nbr, dist, goal, tie, occ_now, occ_nxt, obstacles):
    """PIBT's configuration after ``node`` for its unsettled robots under the constraints,
    the settled ones staying where they are (their cells blocked), or None."""
    moving = node.order
    config = node.config
    blocked = obstacles.ravel().copy()
    blocked[config[node.settled]] = True
    local = {int(robot): k for k, robot in enumerate(moving.tolist())}
    nxt = pibt_step(
        config[moving],
        np.arange(len(moving), dtype=np.int64),
        moving,
        dist,
        nbr,
        blocked,
        tie,
        np.array([local[i] for i in who], dtype=np.int64),
        np.array(where, dtype=np.int64),
        occ_now,
        occ_nxt,
        NO_AVOID,
    )
    if nxt.size == 0 and len(moving):
        return None
    successor = config.copy()
    successor[moving] = nxt
    return successor


def _lower_costs(source, stack, best) -> None:
    """Lower the costs reachable through ``source``'s edges (Dijkstra from it, each edge with
    its step's cost); a node made cheaper goes back on the stack while it may beat ``best``."""
    heap = [(source.cost, id(source), source)]
    while heap:
        cost, _, node = heapq.heappop(heap)
        if cost > node.cost:
            continue
        for nxt, step in node.neighbours.values():
            if node.cost + step < nxt.cost:
                nxt.cost = node.cost + step
                nxt.parent = node
                heapq.heappush(heap, (nxt.cost, id(nxt), nxt))
                if best is not None and nxt.cost + nxt.h < best.cost:
                    stack.append(nxt)


@numba.njit(cache=True, nogil=True)
def _online_step(
    cfg, prio, goal, dist, nbr, deg, frozen, nxt, occ_now, occ_nxt, cand, key, swap, cells
):  # pragma: no cover (compiled)
    """One PIBT step for online play: every robot but the ``frozen`` ones (which stay), in
    priority order; priorities updated by PIBT's rule. Returns False (and ``nxt`` holding the
    current cells) if the safety net refused the step."""
    n = cfg.shape[0]
    cw = np.flatnonzero(frozen).astype(np.int64)
    cv = cfg[cw].astype(np.int64)
    order = _order(prio)
    ok = _configure(
        cfg, order, cw, cv, cw.shape[0], nxt, occ_now, occ_nxt, dist, nbr, deg, goal, cand, key,
        swap, cells, False,
    )  # fmt: skip
    if not ok and swap:  # never seen; PIBT without the swap operation as a second line
        ok = _configure(
            cfg, order, cw, cv, cw.shape[0], nxt, occ_now, occ_nxt, dist, nbr, deg, goal, cand,
            key, False, cells, False,
        )  # fmt: skip
    if not ok:
        for i in range(n):
            nxt[i] = cfg[i]
    for i in range(n):
        if nxt[i] != goal[i]:
            prio[i] += 1.0
        else:
            prio[i] -= np.floor(prio[i])
    return ok


class OnlinePIBT:
    """PIBT step by step for robots that never leave the grid (classical MAPF and lifelong
    play), with LaCAM3's swap and moving obstacles handled so that no robot ever runs into
    another.

    A moving obstacle's cell is never entered, nor, under ``bounce``, the cell it enters next
    (known from its heading, as the rules' step 1 picks it). Under ``random_walk`` any free
    neighbour of it may be its next cell: a robot may still step there (the obstacle may stop
    it, an obstacle collision), but then no robot follows it into the cell it leaves, so a robot
    stopped that way is never run into (the online ``pibt`` before mrpp-bench 0.8 blocked those
    cells outright, which left robots next to a trapped obstacle unable to move at all: the jams
    of the lifelong Moving ids). Robots stopped for good (``collision="terminate"``) stay.

    Args:
        obstacles: ``bool (H, W)`` static obstacles.
        goals: ``(N, 2)`` the robots' goals (``set_goals`` changes them).
        starts: ``(N, 2)`` their cells at the start (for the initial priorities).
        seed: Tie-breaking keys are drawn each step from a generator of this seed.
        swap: LaCAM3's swap operation (default on).
    """

    def __init__(
        self,
        obstacles: np.ndarray,
        goals: np.ndarray,
        starts: np.ndarray,
        seed: int | None = 0,
        swap: bool = True,
    ) -> None:
        self.obstacles = np.ascontiguousarray(obstacles, dtype=bool)
        self.height, self.width = self.obstacles.shape
        self.nbr = neighbour_table(self.obstacles)
        self.deg = (self.nbr >= 0).sum(axis=1).astype(np.int64)
        self.goal = _flat(goals, self.width)
        self.dist = _distances32(self.nbr, self.goal)
        #: Distance tables built (one per robot at the start, one per new goal after).
        self.tables_built = len(self.goal)
        n, cells = len(self.goal), self.obstacles.size
        start = _flat(starts, self.width)
        self.prio = initial_priorities(self.dist[np.arange(n), start])
        self.rng = np.random.default_rng(seed)
        self.swap = swap
        self._nxt = np.empty(n, dtype=np.int64)
        self._occ_now = np.full(cells, NONE, dtype=np.int64)
        self._occ_nxt = np.full(cells, NONE, dtype=np.int64)
        self._held = np.zeros(cells, dtype=np.bool_)
        self._cand = np.empty((n, 5), dtype=np.int64)
        self._key = np.empty((n, 5), dtype=np.float64)
        #: Steps each robot has waited in a row off its goal.
        self.waited = np.zeros(n, dtype=np.int64)
        #: Steps whose PIBT result the safety net refused (everyone waited instead).
        self.refused = 0

    #: Waits off the goal before staying starts to cost (``STAY_STEP`` more per wait after).
    PATIENCE = 3
    STAY_STEP = 0.5

    def set_goals(self, goals: np.ndarray, cells: np.ndarray | None = None) -> None:
        """New goals (lifelong arrivals): the robots whose goal changed get a new table
        (``cells``, the robots' cells, is for ``GuidedPIBT``'s paths)."""
        flat = _flat(goals, self.width)
        changed = np.flatnonzero(flat != self.goal)
        if changed.size:
            self.goal = flat
            self.dist[changed] = _distances32(self.nbr, flat[changed])
            self.tables_built += changed.size

    def step(
        self,
        cells: np.ndarray,
        frozen: np.ndarray | None = None,
        blocked: np.ndarray | None = None,
        risky: np.ndarray | None = None,
        want: np.ndarray | None = None,
    ) -> np.ndarray:
        """The robots' next cells ``(N, 2)`` from ``cells`` (``(N, 2)``).

        Args:
            cells: Every robot's cell.
            frozen: ``bool (N,)`` robots that stay where they are.
            blocked: ``bool (H*W,)`` cells no robot may enter.
            risky: ``bool (H*W,)`` cells a robot may enter but nobody follows it from.
            want: ``(N, 2)`` a cell each robot takes first where it can (a planner's next
                cell: PIBT as the executor of a plan); rows of -1 for none.
        """
        n, size = len(self.goal), self.obstacles.size
        cfg = _flat(cells, self.width)
        frozen = np.zeros(n, dtype=np.bool_) if frozen is None else frozen
        blocked = np.zeros(size, dtype=np.bool_) if blocked is None else blocked
        risky = np.zeros(size, dtype=np.bool_) if risky is None else risky
        tie = self.rng.random(size)
        stay_cost = np.maximum(self.waited - self.PATIENCE + 1, 0) * self.STAY_STEP
        wanted = np.empty(0, dtype=np.int64)
        if want is not None:
            want = np.asarray(want, dtype=np.int64)
            wanted = np.where(want[:, 0] >= 0, want[:, 0] * self.width + want[:, 1], -1)
        self.refused += not _online_step(
            cfg, self.prio, self.goal, self.dist, self.nbr, self.deg, frozen, self._nxt,
            self._occ_now, self._occ_nxt, self._cand, self._key, self.swap,
            (blocked, risky, self._held, tie, stay_cost.astype(np.float64), wanted),
        )  # fmt: skip
        waiting = (self._nxt == cfg) & (cfg != self.goal)
        self.waited = np.where(waiting, self.waited + 1, 0)
        return np.stack(np.divmod(self._nxt, self.width), axis=1)


def moving_obstacle_flags(world) -> tuple[np.ndarray, np.ndarray]:
    """``(blocked, risky)`` cells (flat, ``bool (H*W,)``) of a world's moving obstacles for
    ``OnlinePIBT.step``: their cells, and under ``bounce`` the cell each enters next (blocked)
    or under ``random_walk`` every free neighbour (risky)."""
    from mrpp_bench.core.world import DIRECTIONS, TURN_BACK

    height, width = world.obstacles.shape
    blocked = np.zeros(height * width, dtype=np.bool_)
    risky = np.zeros(height * width, dtype=np.bool_)
    moving = world.moving_positions
    if len(moving) == 0:
        return blocked, risky
    blocked[moving[:, 0] * width + moving[:, 1]] = True
    if world.random_walk:
        for dr, dc in DIRECTIONS.tolist():
            rr, cc = moving[:, 0] + dr, moving[:, 1] + dc
            inside = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width)
            rr, cc = rr[inside], cc[inside]
            free = ~world.obstacles[rr, cc]
            risky[rr[free] * width + cc[free]] = True
        risky &= ~blocked
        return blocked, risky
    # Bounce: ahead, else back, else stay, in index order (the rules' step 1).
    taken = set(map(tuple, moving.tolist()))
    picked: set[tuple[int, int]] = set()
    for (r, c), d in zip(moving.tolist(), world.moving_dirs.tolist(), strict=True):
        for heading in (d, int(TURN_BACK[d])):
            nr, nc = r + int(DIRECTIONS[heading, 0]), c + int(DIRECTIONS[heading, 1])
            inside = 0 <= nr < height and 0 <= nc < width
            if inside and not world.obstacles[nr, nc] and (nr, nc) not in taken | picked:
                picked.add((nr, nc))
                blocked[nr * width + nc] = True
                break
        else:
            picked.add((r, c))
    return blocked, risky


_OPPOSITE = np.array([1, 0, 3, 2], dtype=np.int64)  # up <-> down, left <-> right


@numba.njit(cache=True, nogil=True)
def _heap_push(keys, items, size, key, item):  # pragma: no cover (compiled)
    k = size
    while k > 0:
        parent = (k - 1) // 2
        if keys[parent] <= key:
            break
        keys[k], items[k] = keys[parent], items[parent]
        k = parent
    keys[k], items[k] = key, item
    return size + 1


@numba.njit(cache=True, nogil=True)
def _heap_pop(keys, items, size):  # pragma: no cover (compiled)
    key, item = keys[0], items[0]
    size -= 1
    last_key, last_item = keys[size], items[size]
    k = 0
    while True:
        child = 2 * k + 1
        if child >= size:
            break
        if child + 1 < size and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= last_key:
            break
        keys[k], items[k] = keys[child], items[child]
        k = child
    if size > 0:
        keys[k], items[k] = last_key, last_item
    return key, item, size


@numba.njit(cache=True, nogil=True)
def _guide_path(nbr, start, goal, edge_use, opposite, against, crowd):  # pragma: no cover
    """The cheapest path ``start -> goal`` where a step ``u -> v`` in direction ``a`` costs
    ``1 + against * (guide paths stepping from v the opposite way) + crowd * (guide paths
    leaving v)``: traffic-aware guidance (Chen et al., AAAI 2024). Dijkstra; the cells, start
    first (empty if the goal cannot be reached)."""
    cells = nbr.shape[0]
    dist = np.full(cells, np.inf)
    prev = np.full(cells, NONE, dtype=np.int64)
    keys = np.empty(4 * cells + 1, dtype=np.float64)
    items = np.empty(4 * cells + 1, dtype=np.int64)
    dist[start] = 0.0
    size = _heap_push(keys, items, 0, 0.0, start)
    while size > 0:
        d, u, size = _heap_pop(keys, items, size)
        if d > dist[u]:
            continue
        if u == goal:
            break
        for a in range(4):
            v = nbr[u, a]
            if v < 0:
                continue
            through = 0
            for b in range(4):
                through += edge_use[v, b]
            nd = d + 1.0 + against * edge_use[v, opposite[a]] + crowd * through
            if nd < dist[v]:
                dist[v] = nd
                prev[v] = u
                size = _heap_push(keys, items, size, nd, v)
    if prev[goal] == NONE and goal != start:
        return np.empty(0, dtype=np.int64)
    length = 1
    v = goal
    while v != start:
        v = prev[v]
        length += 1
    path = np.empty(length, dtype=np.int64)
    v = goal
    for k in range(length - 1, -1, -1):
        path[k] = v
        v = prev[v]
    return path


@numba.njit(cache=True, nogil=True)
def _along_path(nbr, path, row, along, off_path):  # pragma: no cover (compiled)
    """``row[v]``: ``off_path`` times the fewest steps from ``v`` to a cell of the guide path,
    plus the path's length left from there (the goal 0): PIBT by this table follows the guide
    path (a step along it lowers the value by 1, any other by less) and comes back to it when
    pushed off. Dijkstra from every path cell, each seeded with its length left."""
    cells = nbr.shape[0]
    row[:] = cells + 1
    keys = np.empty(4 * cells + path.shape[0] + 1, dtype=np.float64)
    items = np.empty(4 * cells + path.shape[0] + 1, dtype=np.int64)
    size = 0
    length = path.shape[0]
    for k in range(length):
        left = (length - 1 - k) * along
        if left < row[path[k]]:
            row[path[k]] = left
            size = _heap_push(keys, items, size, float(left), path[k])
    while size > 0:
        d, u, size = _heap_pop(keys, items, size)
        if d > row[u]:
            continue
        for a in range(4):
            v = nbr[u, a]
            if v >= 0 and row[u] + off_path < row[v]:
                row[v] = row[u] + off_path
                size = _heap_push(keys, items, size, float(row[v]), v)


class GuidedPIBT(OnlinePIBT):
    """``OnlinePIBT`` that follows traffic-aware guide paths instead of shortest paths (the
    guidance of Chen et al., AAAI 2024, "Traffic Flow Optimisation for Lifelong MAPF"): each
    robot, when given a goal, gets the cheapest path to it where stepping against the guide
    paths of the others (``AGAINST`` per path) and through cells many of them use (``CROWD``
    per path) costs extra; its distance table is the steps back to that path plus the path
    left from there. Robots so spread over parallel routes and keep opposite flows apart
    instead of meeting head-on in one corridor. Paths are kept in a count of guide paths per
    directed edge, a robot's taken out when it gets its next goal.
    """

    AGAINST = 2.0
    CROWD = 0.2
    #: A step off the guide path counts as ``OFF_PATH / ALONG`` steps along it in the
    #: robot's table (whole numbers: the table's unit is ``1 / ALONG`` of a step).
    ALONG = 1
    OFF_PATH = 2

    def __init__(self, obstacles, goals, starts, seed=0, swap=True) -> None:
        super().__init__(obstacles, goals, starts, seed=seed, swap=swap)
        n = len(self.goal)
        self.edge_use = np.zeros((self.obstacles.size, 4), dtype=np.int64)
        self.paths: list[np.ndarray] = [np.empty(0, dtype=np.int64)] * n
        start = _flat(starts, self.width)
        for i in range(n):
            self._guide(i, int(start[i]))

    def _guide(self, i: int, cell: int) -> None:
        """Robot ``i``'s guide path from ``cell`` to its goal, its table and the flows."""
        old = self.paths[i]
        if old.size > 1:
            _add_flow(self.nbr, old, self.edge_use, -1)
        path = _guide_path(
            self.nbr, cell, int(self.goal[i]), self.edge_use, _OPPOSITE, self.AGAINST, self.CROWD
        )
        if path.size == 0:  # unreachable: the plain table (it says so)
            self.paths[i] = path
            self.dist[i] = _distances32(self.nbr, self.goal[i : i + 1])[0]
            return
        _add_flow(self.nbr, path, self.edge_use, 1)
        self.paths[i] = path
        row = np.empty(self.obstacles.size, dtype=np.int64)
        _along_path(self.nbr, path, row, self.ALONG, self.OFF_PATH)
        self.dist[i] = row

    def set_goals(self, goals: np.ndarray, cells: np.ndarray | None = None) -> None:
        """New goals: a new guide path from the robot's cell (``cells``) for each."""
        flat = _flat(goals, self.width)
        changed = np.flatnonzero(flat != self.goal)
        if changed.size == 0:
            return
        self.goal = flat
        where = flat if cells is None else _flat(cells, self.width)
        for i in changed.tolist():
            self._guide(i, int(where[i]))
        self.tables_built += changed.size


@numba.njit(cache=True, nogil=True)
def _add_flow(nbr, path, edge_use, sign):  # pragma: no cover (compiled)
    """Add (``sign`` 1) or take out (-1) a path's steps in the count per directed edge."""
    for k in range(path.shape[0] - 1):
        u, v = path[k], path[k + 1]
        for a in range(4):
            if nbr[u, a] == v:
                edge_use[u, a] += sign
