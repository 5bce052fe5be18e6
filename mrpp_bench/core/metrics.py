"""Per-robot episode metrics (SPEC section 4) computed from a trace of ``info`` dicts.

The trace only reads the env's public ``info[agent]`` keys, so it measures any policy the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mrpp_bench.core.world import COLLISION_KINDS

Cell = tuple[int, int]


@dataclass
class RobotTrace:
    """What one robot did: its cells per step and its collisions."""

    start: Cell
    goal: Cell
    optimal_length: int
    cells: list[Cell] = field(default_factory=list)
    collisions: dict[str, int] = field(
        default_factory=lambda: {k: 0 for k in COLLISION_KINDS if k is not None}
    )
    steps: int = 0
    reached: bool = False


class EpisodeTrace:
    """Accumulates ``info`` dicts of one episode, from reset to the end.

    Args:
        infos: The ``info`` dict returned by ``reset``.
    """

    def __init__(self, infos: dict[str, dict[str, Any]]) -> None:
        self.robots: dict[str, RobotTrace] = {}
        for agent, info in infos.items():
            cell = tuple(info["cell"])
            self.robots[agent] = RobotTrace(
                start=cell,
                goal=tuple(info["goal"]),
                optimal_length=int(info["optimal_length"]),
                cells=[cell],
            )

    def record(self, infos: dict[str, dict[str, Any]]) -> None:
        """Add the ``info`` dict of one step (only robots that acted in it appear)."""
        for agent, info in infos.items():
            robot = self.robots[agent]
            robot.cells.append(tuple(info["cell"]))
            robot.steps = int(info["steps"])
            robot.reached = bool(info["reached"])
            if info["collided"] is not None:
                robot.collisions[info["collided"]] += 1


@dataclass(frozen=True)
class RobotMetrics:
    """SPEC section 4 per-robot metrics (the planner columns come with the baselines)."""

    agent: str
    reached: bool
    steps: int
    path_length: int
    optimal_length: int
    path_ratio: float
    collisions_wall: int
    collisions_obstacle: int
    collisions_robot: int
    cells_visited: int


def robot_metrics(trace: EpisodeTrace) -> list[RobotMetrics]:
    """Per-robot metrics: ``path_length`` counts moves (waits excluded), ``path_ratio`` is
    ``path_length / optimal_length`` for robots that reached (NaN otherwise)."""
    rows = []
    for agent, robot in trace.robots.items():
        moves = sum(1 for a, b in zip(robot.cells, robot.cells[1:], strict=False) if a != b)
        ratio = moves / robot.optimal_length if robot.reached and robot.optimal_length else math.nan
        rows.append(
            RobotMetrics(
                agent=agent,
                reached=robot.reached,
                steps=robot.steps,
                path_length=moves,
                optimal_length=robot.optimal_length,
                path_ratio=ratio,
                collisions_wall=robot.collisions["wall"],
                collisions_obstacle=robot.collisions["obstacle"],
                collisions_robot=robot.collisions["robot"],
                cells_visited=len(set(robot.cells)),
            )
        )
    return rows


def format_robot_metrics(rows: list[RobotMetrics]) -> str:
    """A plain-text table of per-robot metrics."""
    header = (
        f"{'agent':<10}{'reached':>8}{'steps':>7}{'path':>6}{'L*':>5}{'ratio':>7}"
        f"{'c_wall':>8}{'c_obst':>8}{'c_robot':>8}{'visited':>8}"
    )
    lines = [header]
    for m in rows:
        ratio = "-" if math.isnan(m.path_ratio) else f"{m.path_ratio:.2f}"
        lines.append(
            f"{m.agent:<10}{m.reached!s:>8}{m.steps:>7}{m.path_length:>6}{m.optimal_length:>5}"
            f"{ratio:>7}{m.collisions_wall:>8}{m.collisions_obstacle:>8}"
            f"{m.collisions_robot:>8}{m.cells_visited:>8}"
        )
    return "\n".join(lines)
