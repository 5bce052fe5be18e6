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

import heapq
from dataclasses import dataclass, field

import numpy as np

from mrpp_bench.core.search import bfs_distances

_MOVES = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))  # wait first: ties prefer waiting late


@dataclass
class Reservations:
    """Cells and moves taken by already-planned robots, by time step."""

    vertex: set[tuple[int, int, int]] = field(default_factory=set)  # (t, r, c)
    edge: set[tuple[int, int, int, int, int]] = field(default_factory=set)  # (t, r0, c0, r1, c1)
    forever: dict[tuple[int, int], int] = field(default_factory=dict)  # cell -> from time t
    last_use: dict[tuple[int, int], int] = field(default_factory=dict)  # cell -> last time held

    def blocked(self, t: int, cell: tuple[int, int]) -> bool:
        since = self.forever.get(cell)
        return (t, *cell) in self.vertex or (since is not None and t >= since)

    def add_transient(self, transient: dict[tuple[int, int], int]) -> None:
        """Keep each cell clear from time 1 to its time (``cell -> last blocked t``)."""
        for (r, c), until in transient.items():
            for t in range(1, until + 1):
                self.vertex.add((t, r, c))

    def add_path(self, path: list[tuple[int, int]], stays_at_goal: bool) -> None:
        for t, cell in enumerate(path):
            self.vertex.add((t, *cell))
            self.last_use[cell] = max(self.last_use.get(cell, -1), t)
            if t + 1 < len(path) and path[t + 1] != cell:
                self.edge.add((t, *cell, *path[t + 1]))
        if stays_at_goal:
            self.forever[path[-1]] = len(path) - 1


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
    height, width = obstacles.shape
    if heuristic == "distance":
        if distance is None:
            distance = bfs_distances(obstacles, goal)
        if distance[start] < 0:
            return RobotPlan(np.zeros((0, 2), dtype=np.int64), 0, np.zeros((0, 2), dtype=np.int64))
    elif heuristic == "manhattan":
        rows, cols = np.indices((height, width))
        distance = np.abs(rows - goal[0]) + np.abs(cols - goal[1])
    else:
        raise ValueError(f"heuristic must be 'manhattan' or 'distance', got {heuristic!r}")
    # OPEN entries: (f, -t, r, c, t); larger t (= g) first on equal f.
    open_list = [(int(distance[start]), 0, start[0], start[1], 0)]
    parent: dict[tuple[int, int, int], tuple[int, int, int] | None] = {(0, *start): None}
    closed: set[tuple[int, int, int]] = set()
    expanded: list[tuple[int, int]] = []
    while open_list and len(expanded) < max_expansions:
        _, _, r, c, t = heapq.heappop(open_list)
        state = (t, r, c)
        if state in closed:
            continue
        closed.add(state)
        expanded.append((r, c))
        at_goal = (r, c) == goal and _may_finish(reservations, goal, t, stays_at_goal)
        if at_goal or (window is not None and t >= window):
            path = []
            node: tuple[int, int, int] | None = state
            while node is not None:
                path.append(node[1:])
                node = parent[node]
            return RobotPlan(
                np.array(path[::-1], dtype=np.int64), len(expanded), np.array(expanded)
            )
        if t >= horizon:
            continue
        for dr, dc in _MOVES:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < height and 0 <= nc < width) or obstacles[nr, nc]:
                continue
            nxt = (t + 1, nr, nc)
            if nxt in closed or nxt in parent or reservations.blocked(t + 1, (nr, nc)):
                continue
            if (nr, nc) == goal and not _may_finish(reservations, goal, t + 1, stays_at_goal):
                continue  # arriving ends the robot's episode, so it cannot pass its goal
            if (t, nr, nc, r, c) in reservations.edge:
                continue  # the other robot moves (nr, nc) -> (r, c): a swap
            parent[nxt] = state
            heapq.heappush(open_list, (t + 1 + int(distance[nr, nc]), -(t + 1), nr, nc, t + 1))
    return RobotPlan(np.zeros((0, 2), dtype=np.int64), len(expanded), np.array(expanded))


def _may_finish(reservations: Reservations, goal: tuple[int, int], t: int, stays: bool) -> bool:
    # A robot that stays must not sit where an earlier robot passes later.
    return not stays or reservations.last_use.get(goal, -1) < t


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
    reservations = Reservations()
    reservations.add_transient(transient or {})
    # Robots planned later are still on their start cell at time 0.
    for r, c in np.asarray(starts).tolist():
        reservations.vertex.add((0, r, c))
    for k in waiting:
        r, c = np.asarray(starts)[k].tolist()
        reservations.forever[(r, c)] = 0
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
        reservations.vertex.discard((0, *start_cell))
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
