"""Prioritized planning: robots plan one after another with space-time A* and a reservation table.

Robot ``i`` plans around the paths of robots ``0..i-1``: it may not be in a cell another robot
holds at the same time (vertex conflict) nor swap cells with one (edge conflict). The moves are
the environments' (4-connected, or wait). With ``remove_on_goal`` a robot leaves the grid when it
arrives, so its goal is reserved only at its arrival time; otherwise the goal stays reserved from
then on, and a robot may only finish where nobody passes later. Searches are bounded by a time
horizon and an expansion budget, so an unsolvable instance ends with a failure, not a hang.

Heuristic: ``"manhattan"`` (the default) needs no table, so the cells a robot's planning touched
are exactly its space-time expansions; ``"distance"`` (true BFS distances to the goal) expands
fewer states but computes a table over every cell reachable from the goal, and those cells are
reported as touched too (``RobotPlan.expanded`` holds them after the expansions), so that search
ranges stay comparable between methods.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from mrpp_bench.core.search import bfs_distances

# The moves, wait first (ties prefer waiting late); a reserved move out of a cell is stored as
# the bit ``1 << k`` of its index here.
_MOVE_DR = np.array([0, -1, 1, 0, 0], dtype=np.int64)
_MOVE_DC = np.array([0, 0, 0, -1, 1], dtype=np.int64)
_OPPOSITE = np.array([0, 2, 1, 4, 3], dtype=np.int64)
#: ``Reservations.forever`` of a cell nobody holds for good.
NEVER = np.iinfo(np.int64).max


class Reservations:
    """Cells and moves taken by already-planned robots, by time step, as dense arrays.

    Attributes:
        vertex: ``bool (T, H, W)``: a robot holds the cell at time ``t`` (the time axis grows as
            paths need it; times beyond it are free).
        edge: ``uint8 (T, H, W)``: bit ``k`` set when a robot leaves the cell at ``t`` by move
            ``k`` (1 up, 2 down, 3 left, 4 right), for swap checks.
        forever: ``int64 (H, W)``: the time from which a robot holds the cell for good
            (``NEVER`` if none).
        last_use: ``int64 (H, W)``: the last time a planned path holds the cell (-1 if none).
    """

    def __init__(self, shape: tuple[int, int], steps: int = 64) -> None:
        height, width = shape
        self.vertex = np.zeros((max(steps, 1), height, width), dtype=np.bool_)
        self.edge = np.zeros((max(steps, 1), height, width), dtype=np.uint8)
        self.forever = np.full((height, width), NEVER, dtype=np.int64)
        self.last_use = np.full((height, width), -1, dtype=np.int64)
        self._scratch = _Scratch()

    def _reach(self, t: int) -> None:
        """Grow the time axis so that time ``t`` has a slot."""
        steps = self.vertex.shape[0]
        if t < steps:
            return
        grown = max(2 * steps, t + 1)
        extra = (grown - steps, *self.vertex.shape[1:])
        self.vertex = np.concatenate([self.vertex, np.zeros(extra, dtype=np.bool_)])
        self.edge = np.concatenate([self.edge, np.zeros(extra, dtype=np.uint8)])

    def hold(self, t: int, cell: tuple[int, int]) -> None:
        """Reserve ``cell`` at time ``t``."""
        self._reach(t)
        self.vertex[t, cell[0], cell[1]] = True

    def release(self, t: int, cell: tuple[int, int]) -> None:
        """Free ``cell`` at time ``t``."""
        if t < self.vertex.shape[0]:
            self.vertex[t, cell[0], cell[1]] = False

    def add_transient(self, transient: dict[tuple[int, int], int]) -> None:
        """Keep each cell clear from time 1 to its time (``cell -> last blocked t``)."""
        for (r, c), until in transient.items():
            self._reach(until)
            self.vertex[1 : until + 1, r, c] = True

    def add_path(self, path: Sequence[tuple[int, int]] | np.ndarray, stays_at_goal: bool) -> None:
        """Reserve a timed path (``path[t]`` the cell at time ``t``); with ``stays_at_goal`` its
        last cell is held for good from its arrival."""
        cells = np.asarray(path, dtype=np.int64).reshape(-1, 2)
        if len(cells) == 0:
            return
        self._reach(len(cells) - 1)
        times = np.arange(len(cells))
        rows, cols = cells[:, 0], cells[:, 1]
        self.vertex[times, rows, cols] = True
        np.maximum.at(self.last_use, (rows, cols), times)
        step = cells[1:] - cells[:-1]
        moved = np.abs(step).sum(axis=1) == 1
        # Move index of each step: up 1, down 2, left 3, right 4.
        code = np.where(
            step[:, 0] == -1, 1, np.where(step[:, 0] == 1, 2, np.where(step[:, 1] == -1, 3, 4))
        )
        at = times[:-1][moved]
        np.bitwise_or.at(
            self.edge, (at, rows[:-1][moved], cols[:-1][moved]), (1 << code[moved]).astype(np.uint8)
        )
        if stays_at_goal:
            self.forever[rows[-1], cols[-1]] = len(cells) - 1


class _Scratch:
    """Search buffers reused between the searches on one ``Reservations`` (a stamp marks the
    hash slots the current search wrote, so nothing is cleared between searches)."""

    def __init__(self) -> None:
        self.capacity = 0
        self.stamp = 0
        self.heap = np.empty(0, dtype=np.int64)
        self.expanded = np.empty(0, dtype=np.int64)

    def ensure(self, states: int, max_expansions: int) -> None:
        pushes = min(5 * max_expansions + 1, states)
        capacity = 1024
        while capacity < 2 * pushes:
            capacity *= 2
        if capacity > self.capacity:
            self.capacity = capacity
            self.slot_stamp = np.zeros(capacity, dtype=np.int32)
            self.slot_key = np.empty(capacity, dtype=np.int64)
            self.slot_parent = np.empty(capacity, dtype=np.int64)
            self.stamp = 0
        if len(self.heap) < pushes + 1:
            self.heap = np.empty(pushes + 1, dtype=np.int64)
        if len(self.expanded) < min(max_expansions, states):
            self.expanded = np.empty(min(max_expansions, states), dtype=np.int64)
        self.stamp += 1
        if self.stamp == np.iinfo(np.int32).max:
            self.slot_stamp[:] = 0
            self.stamp = 1


@dataclass(frozen=True)
class RobotPlan:
    """One robot's plan: ``path[t]`` is its cell at time ``t``; empty if it found none."""

    path: np.ndarray
    expansions: int
    expanded: np.ndarray  # the cells its planning touched (heuristic table cells included)

    @property
    def found(self) -> bool:
        return len(self.path) > 0


@dataclass(frozen=True)
class PrioritizedResult:
    """Plans of all robots, in priority (index) order."""

    plans: list[RobotPlan]

    @property
    def success(self) -> bool:
        return all(plan.found for plan in self.plans)


def _bits(n: int) -> int:
    return max(int(n).bit_length(), 1)


def space_time_astar(
    obstacles: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    reservations: Reservations,
    stays_at_goal: bool,
    horizon: int,
    max_expansions: int,
    distance: np.ndarray | None = None,
    heuristic: str = "manhattan",
    window: int | None = None,
) -> RobotPlan:
    """Earliest conflict-free path of one robot, or an empty plan within the bounds.

    OPEN is ordered by ``f = t + h``, then the later time, then the row and the column of the
    cell, so the search is deterministic; an expansion is a pop from OPEN (each space-time state
    enters OPEN once). The loop is compiled (``_search``); ``tests/baselines/prioritized_python.py``
    keeps the pure-Python search it must match exactly.

    With a ``window`` ``w`` (windowed planning, as in RHCR), conflicts are resolved for the
    first ``w`` steps only: the path ends at the goal or at time ``w``, whichever the search
    reaches first in order of ``t + h`` (the cost to go from time ``w`` on counted by the
    heuristic), and the robot is to be replanned before it runs out.

    Args:
        obstacles: Static map.
        start: Cell at time 0.
        goal: Goal cell.
        reservations: What earlier robots hold.
        stays_at_goal: The robot remains on its goal after arriving (``on_goal="stay"``).
        horizon: Latest arrival time considered.
        max_expansions: Expansion budget.
        distance: BFS distances to ``goal`` for ``heuristic="distance"``, computed if not given.
        heuristic: ``"manhattan"`` or ``"distance"`` (see the module docstring).
        window: Steps whose conflicts are resolved (None: all, up to ``horizon``).
    """
    obstacles = np.asarray(obstacles, dtype=np.bool_)
    height, width = obstacles.shape
    nothing = np.zeros((0, 2), dtype=np.int64)
    if heuristic == "distance":
        if distance is None:
            distance = bfs_distances(obstacles, goal)
        if distance[start] < 0:
            return RobotPlan(nothing, 0, nothing)
        table = np.asarray(distance, dtype=np.int64)
        use_table = True
    elif heuristic == "manhattan":
        table = np.zeros((1, 1), dtype=np.int64)
        use_table = False
    else:
        raise ValueError(f"heuristic must be 'manhattan' or 'distance', got {heuristic!r}")
    horizon = int(horizon)
    # OPEN keys pack (f, latest time first, row, column) into one int64.
    col_bits, row_bits, time_bits = _bits(width), _bits(height), _bits(horizon + 1)
    f_bound = horizon + 1 + (height * width if use_table else height + width)
    if col_bits + row_bits + time_bits + _bits(f_bound) > 62:
        raise ValueError(
            f"a {height}x{width} map with a horizon of {horizon} steps is too large for the "
            "space-time search's keys; use a shorter max_steps or a smaller map"
        )
    scratch = reservations._scratch
    states = (horizon + 1) * height * width
    scratch.ensure(states, max_expansions)
    goal_state, count, length = _search(
        obstacles,
        int(start[0]),
        int(start[1]),
        int(goal[0]),
        int(goal[1]),
        reservations.vertex,
        reservations.edge,
        reservations.forever,
        reservations.last_use,
        bool(stays_at_goal),
        horizon,
        int(max_expansions),
        table,
        use_table,
        -1 if window is None else int(window),
        col_bits,
        row_bits,
        time_bits,
        scratch.slot_stamp,
        scratch.slot_key,
        scratch.slot_parent,
        np.int32(scratch.stamp),
        scratch.heap,
        scratch.expanded,
    )
    flat = scratch.expanded[:count]
    expanded = np.stack([flat // width, flat % width], axis=1)
    if goal_state < 0:
        return RobotPlan(nothing, count, expanded)
    path = _trace(
        goal_state,
        length,
        height * width,
        width,
        scratch.slot_stamp,
        scratch.slot_key,
        scratch.slot_parent,
        np.int32(scratch.stamp),
    )
    return RobotPlan(path, count, expanded)


@numba.njit(cache=True, nogil=True, inline="always")
def _slot(state: int, mask: int) -> int:
    mixed = state * -7046029254386353131  # Fibonacci hashing (the int64 of 0x9E3779B97F4A7C15)
    return (mixed ^ (mixed >> 29)) & mask


@numba.njit(cache=True, nogil=True)
def _find(state, stamps, keys, stamp):
    """The hash slot holding ``state``, or the free slot where it would go (as ``-1 - slot``)."""
    mask = len(keys) - 1
    i = _slot(state, mask)
    while stamps[i] == stamp:
        if keys[i] == state:
            return i
        i = (i + 1) & mask
    return -1 - i


@numba.njit(cache=True, nogil=True)
def _search(
    obstacles,
    sr,
    sc,
    gr,
    gc,
    vertex,
    edge,
    forever,
    last_use,
    stays,
    horizon,
    max_expansions,
    table,
    use_table,
    window,
    col_bits,
    row_bits,
    time_bits,
    stamps,
    keys,
    parents,
    stamp,
    heap,
    expanded,
):
    """Space-time A*; returns ``(goal state or -1, expansions, path length)``. A state is
    ``t * H * W + r * W + c``; its parent is kept in an open-addressing hash."""
    height, width = obstacles.shape
    cells = height * width
    steps = vertex.shape[0]
    row_shift = col_bits
    time_shift = col_bits + row_bits
    f_shift = time_shift + time_bits
    latest = (1 << time_bits) - 1
    col_mask = (1 << col_bits) - 1
    row_mask = (1 << row_bits) - 1

    start = sr * width + sc
    slot = -1 - _find(start, stamps, keys, stamp)
    stamps[slot], keys[slot], parents[slot] = stamp, start, -1
    h0 = table[sr, sc] if use_table else abs(sr - gr) + abs(sc - gc)
    heap[0] = (h0 << f_shift) | (latest << time_shift) | (sr << row_shift) | sc
    size = 1
    count = 0
    while size > 0 and count < max_expansions:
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
        t = latest - ((top >> time_shift) & latest)
        r = (top >> row_shift) & row_mask
        c = top & col_mask
        expanded[count] = r * width + c
        count += 1
        state = t * cells + r * width + c
        at_goal = r == gr and c == gc and (not stays or last_use[gr, gc] < t)
        if at_goal or (window >= 0 and t >= window):
            return state, count, t + 1
        if t >= horizon:
            continue
        nt = t + 1
        for k in range(5):
            nr, nc = r + _MOVE_DR[k], c + _MOVE_DC[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width or obstacles[nr, nc]:
                continue
            if nt < steps and vertex[nt, nr, nc]:
                continue
            if nt >= forever[nr, nc]:
                continue
            nxt = nt * cells + nr * width + nc
            where = _find(nxt, stamps, keys, stamp)
            if where >= 0:
                continue  # already in OPEN or expanded
            if nr == gr and nc == gc and stays and last_use[gr, gc] >= nt:
                continue  # arriving ends the robot's episode, so it cannot pass its goal
            if k > 0 and t < steps and edge[t, nr, nc] & (1 << _OPPOSITE[k]):
                continue  # the other robot moves (nr, nc) -> (r, c): a swap
            slot = -1 - where
            stamps[slot], keys[slot], parents[slot] = stamp, nxt, state
            h = table[nr, nc] if use_table else abs(nr - gr) + abs(nc - gc)
            key = ((nt + h) << f_shift) | ((latest - nt) << time_shift) | (nr << row_shift) | nc
            j = size
            size += 1
            while j > 0:
                p = (j - 1) >> 1
                if heap[p] <= key:
                    break
                heap[j] = heap[p]
                j = p
            heap[j] = key
    return -1, count, 0


@numba.njit(cache=True, nogil=True)
def _trace(goal_state, length, cells, width, stamps, keys, parents, stamp):
    """The path ``(length, 2)`` from the start to ``goal_state`` through the parents."""
    path = np.empty((length, 2), dtype=np.int64)
    state = goal_state
    for i in range(length - 1, -1, -1):
        cell = state % cells
        path[i, 0], path[i, 1] = cell // width, cell % width
        state = parents[_find(state, stamps, keys, stamp)]
    return path


def prioritized_plan(
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    remove_on_goal: bool = True,
    horizon: int = 256,
    max_expansions: int = 200_000,
    transient: dict[tuple[int, int], int] | None = None,
    heuristic: str = "manhattan",
    window: int | None = None,
) -> PrioritizedResult:
    """Plan all robots in index order.

    A robot that finds no plan waits where it is for good. Robots planned before it did not
    know that and may pass its cell, so the plan is made again with every robot that failed
    so far held on its start from the beginning, until no new robot fails.

    Args:
        obstacles: Boolean ``(H, W)`` static map.
        starts: ``(N, 2)`` start cells at time 0.
        goals: ``(N, 2)`` goal cells.
        remove_on_goal: Robots leave the grid on arrival (the environments' default).
        horizon: Latest arrival time.
        max_expansions: Budget per robot and round.
        transient: Cells to keep clear up to a time (``cell -> last blocked t``), e.g. around
            moving obstacles seen now.
        heuristic: ``"manhattan"`` or ``"distance"`` (BFS tables, one per goal, whose cells are
            added to the ``expanded`` cells of the first robot that used each).
        window: Resolve conflicts for this many steps only (``space_time_astar``).

    Returns:
        One plan per robot (expansions summed over the rounds); a robot without a plan has an
        empty path (``success`` is False).
    """
    waiting: set[int] = set()
    spent = np.zeros(len(starts), dtype=np.int64)
    while True:
        plans = _plan_round(
            obstacles,
            starts,
            goals,
            remove_on_goal,
            horizon,
            max_expansions,
            transient,
            heuristic,
            waiting,
            window,
        )
        spent += [plan.expansions for plan in plans]
        failed = {k for k, plan in enumerate(plans) if not plan.found}
        if failed <= waiting:
            break
        waiting |= failed
    plans = [
        RobotPlan(plan.path, int(total), plan.expanded)
        for plan, total in zip(plans, spent, strict=True)
    ]
    return PrioritizedResult(plans)


def _plan_round(
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    remove_on_goal: bool,
    horizon: int,
    max_expansions: int,
    transient: dict[tuple[int, int], int] | None,
    heuristic: str,
    waiting: set[int],
    window: int | None = None,
) -> list[RobotPlan]:
    """One round of prioritized planning; the robots in ``waiting`` stay on their starts."""
    obstacles = np.asarray(obstacles, dtype=bool)
    reservations = Reservations(obstacles.shape)
    reservations.add_transient(transient or {})
    # Robots planned later are still on their start cell at time 0.
    for r, c in np.asarray(starts).tolist():
        reservations.hold(0, (r, c))
    for k in waiting:
        r, c = np.asarray(starts)[k].tolist()
        reservations.forever[r, c] = 0
    distances: dict[tuple[int, int], np.ndarray] = {}
    plans = []
    nothing = np.zeros((0, 2), dtype=np.int64)
    for k, (start, goal) in enumerate(
        zip(np.asarray(starts).tolist(), np.asarray(goals).tolist(), strict=True)
    ):
        if k in waiting:
            plans.append(RobotPlan(nothing, 0, nothing))
            continue
        start_cell, goal_cell = (start[0], start[1]), (goal[0], goal[1])
        reservations.release(0, start_cell)
        table_cells = None
        if heuristic == "distance" and goal_cell not in distances:
            distances[goal_cell] = bfs_distances(obstacles, goal_cell)
            table_cells = np.argwhere(distances[goal_cell] >= 0)
        plan = space_time_astar(
            obstacles,
            start_cell,
            goal_cell,
            reservations,
            stays_at_goal=not remove_on_goal,
            horizon=horizon,
            max_expansions=max_expansions,
            distance=distances.get(goal_cell),
            heuristic=heuristic,
            window=window,
        )
        if table_cells is not None:
            # The table touched every cell reachable from the goal: part of the search range.
            touched = np.concatenate([plan.expanded.reshape(-1, 2), table_cells])
            plan = RobotPlan(plan.path, plan.expansions, touched)
        if plan.found:
            path = [tuple(p) for p in plan.path.tolist()]
            # A windowed path may end short of the goal: only a robot on its goal stays.
            reservations.add_path(path, not remove_on_goal and path[-1] == goal_cell)
        else:
            # It will wait where it is: keep others out of its cell.
            reservations.forever[start_cell] = 0
        plans.append(plan)
    return plans
