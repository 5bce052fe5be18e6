"""The pure-Python space-time A* that ``mrpp_bench.baselines.prioritized`` compiled (as of commit
dd09b51), kept as the oracle the compiled search must match exactly: the same paths, expansion
counts and expanded cells in the same order, under the same reservations.
"""

from __future__ import annotations

import heapq
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from mrpp_bench.baselines import prioritized
from mrpp_bench.baselines.prioritized import RobotPlan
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
    """``mrpp_bench.baselines.prioritized.space_time_astar`` as it was in Python (same
    arguments), over this module's ``Reservations``."""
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


class PlanningReservations(Reservations):
    """This module's reservations with the methods ``prioritized_plan`` calls."""

    def __init__(self, shape: tuple[int, int] | None = None) -> None:
        super().__init__()

    def hold(self, t: int, cell: tuple[int, int]) -> None:
        self.vertex.add((t, *cell))

    def release(self, t: int, cell: tuple[int, int]) -> None:
        self.vertex.discard((t, *cell))


@contextmanager
def python_search():
    """Within the block, ``mrpp_bench.baselines.prioritized.prioritized_plan`` plans with this
    module's search and reservations (as before the search was compiled)."""
    saved = prioritized.Reservations, prioritized.space_time_astar
    prioritized.Reservations, prioritized.space_time_astar = PlanningReservations, space_time_astar
    try:
        yield
    finally:
        prioritized.Reservations, prioritized.space_time_astar = saved
