"""The metrics of ``docs/rules.md`` ("Metrics"), computed from an episode trace for any method.

A trace is built from what every method produces the same way: the env's ``info`` dicts, plus,
per step and robot, the cells the method searched (a planner's expanded cells; nothing for a
learned policy) and the wall time it spent choosing actions. ``robot_metrics`` and
``episode_metrics`` turn a trace into rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrpp_bench.core.world import COLLISION_KINDS

Cell = tuple[int, int]
KINDS = tuple(k for k in COLLISION_KINDS if k is not None)


@dataclass
class RobotTrace:
    """What one robot did: its cell after every step, collisions, and what was searched for it."""

    start: Cell
    goal: Cell
    optimal_length: int
    cells: list[Cell] = field(default_factory=list)
    collisions: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    steps: int = 0
    reached: bool = False
    searched_per_step: list[np.ndarray] = field(default_factory=list)
    decision_s: float = 0.0
    rewards: list[float] = field(default_factory=list)
    expansions: int = 0
    replans: int = 0
    bypasses: int = 0
    goals_reached: int = 0
    #: Lifelong (``on_goal="next"``): ``(service time, lower bound)`` of every goal reached.
    services: list[tuple[int, int]] = field(default_factory=list)
    #: Lifelong: the current goal's issue step and lower bound.
    goal_issued: int = 0
    goal_lb: int = 0
    #: Lifelong: the robot's goal at every step (step 0 first), for recordings.
    goal_cells: list[Cell] = field(default_factory=list)
    #: Lifelong: the step of each of its arrivals.
    arrival_steps: list[int] = field(default_factory=list)

    @property
    def searched(self) -> set[Cell]:
        """Every cell searched for this robot: the union of ``searched_per_step``."""
        return _cell_set(self.searched_per_step)


def _flat_dict(row: Any) -> dict[str, Any]:
    """``dataclasses.asdict`` of a dataclass whose fields are all scalars, without its
    recursive deep copy (a sweep builds one per robot and per episode)."""
    return {name: getattr(row, name) for name in row.__dataclass_fields__}


def _stacked(arrays: list[np.ndarray]) -> np.ndarray:
    """Some ``(k, 2)`` arrays of cells as one."""
    return np.concatenate(arrays) if arrays else np.zeros((0, 2), dtype=np.int64)


def _bounding_box(cells: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """The lowest corner and the shape of the box around ``(k, 2)`` cells."""
    if len(cells) == 0:
        return np.zeros(2, dtype=np.int64), (0, 0)
    low = cells.min(axis=0)
    return low, tuple(int(v) for v in cells.max(axis=0) - low + 1)


def _cell_mask(
    cells: np.ndarray, box: tuple[np.ndarray, tuple[int, int]] | None = None
) -> np.ndarray:
    """A Boolean mask over ``box`` (``_bounding_box``; the cells' own if not given), True at
    ``(k, 2)`` cells: much faster than ``np.unique(axis=0)``'s sort, and exact for any
    integer cells."""
    low, shape = _bounding_box(cells) if box is None else box
    mask = np.zeros(shape, dtype=np.bool_)
    mask[cells[:, 0] - low[0], cells[:, 1] - low[1]] = True
    return mask


def _cell_set(arrays: list[np.ndarray]) -> set[Cell]:
    """The distinct cells of some ``(k, 2)`` arrays."""
    cells = _stacked(arrays)
    box = _bounding_box(cells)
    return set(map(tuple, (np.argwhere(_cell_mask(cells, box)) + box[0]).tolist()))


@dataclass(frozen=True)
class SolverRecord:
    """A joint MAPF solver's work in one episode.

    Attributes:
        solved: Whether it found a plan (the last one, after any replans) for every robot;
            None for a method that decides step by step (``pibt``).
        runtime_s: Wall time of all its solver calls (the plan at reset and any replans).
        nodes: Search nodes (or PIBT steps) of all its calls.
        calls: Solver calls (1 + replans).
        planned_soc: Sum of costs of the first plan, as the solver counts it (NaN if none);
            for an optimal solver (``cbs``) the optimum the others are compared with.
    """

    solved: bool | None
    runtime_s: float
    nodes: int
    calls: int
    planned_soc: float = math.nan


class EpisodeTrace:
    """Accumulates one episode, from the ``info`` dict of ``reset`` to the end.

    Args:
        infos: The ``info`` dict returned by ``reset``.
    """

    def __init__(self, infos: dict[str, dict[str, Any]]) -> None:
        self.robots: dict[str, RobotTrace] = {}
        self.length = 0
        #: Moving-obstacle cells per step (``(M, 2)`` arrays, step 0 first) when the caller keeps
        #: them (recordings and figures); empty otherwise.
        self.moving: list[np.ndarray] = []
        #: A joint solver's record of the episode (``set_solver_stats``); None for methods
        #: that plan robot by robot or learn.
        self.solver: SolverRecord | None = None
        #: Per robot, ``(step, Q values)`` of the decisions of a learned policy when the caller
        #: keeps them (recordings); empty otherwise.
        self.q_values: dict[str, list[tuple[int, np.ndarray]]] = {}
        #: A lifelong episode (``on_goal="next"``: its infos count ``goals_reached``).
        self.lifelong = any("goals_reached" in info for info in infos.values())
        for agent, info in infos.items():
            cell = tuple(info["cell"])
            self.robots[agent] = RobotTrace(
                start=cell,
                goal=tuple(info["goal"]),
                optimal_length=int(info["optimal_length"]),
                cells=[cell],
                goal_lb=int(info["optimal_length"]),
                goal_cells=[tuple(info["goal"])] if self.lifelong else [],
            )

    def record_decision(
        self,
        searched: dict[str, np.ndarray] | None = None,
        decision_s: dict[str, float] | None = None,
    ) -> None:
        """Add what the method searched (``(k, 2)`` cells per robot) and the time it took."""
        for agent, cells in (searched or {}).items():
            robot = self.robots[agent]
            arr = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
            robot.searched_per_step.append(arr)
        for agent, seconds in (decision_s or {}).items():
            self.robots[agent].decision_s += seconds

    def record_q_values(self, q_values: dict[str, Any]) -> None:
        """Keep the action values a learned policy computed for its decision at this step."""
        for agent, values in q_values.items():
            self.q_values.setdefault(agent, []).append(
                (self.length, np.asarray(values, dtype=np.float64).copy())
            )

    def record(
        self, infos: dict[str, dict[str, Any]], rewards: dict[str, float] | None = None
    ) -> None:
        """Add the ``info`` dict (and rewards) of one step; only robots that acted appear."""
        self.length += 1
        for agent, reward in (rewards or {}).items():
            self.robots[agent].rewards.append(float(reward))
        lifelong = self.lifelong
        for agent, info in infos.items():
            self._record_robot(
                self.robots[agent],
                info["cell"],
                info["steps"],
                info["reached"],
                info["collided"],
                info["goal"] if lifelong else None,
                info["goals_reached"] if lifelong else 0,
                info["goal_issued"] if lifelong else 0,
                info["optimal_length"],
            )

    def record_robots(
        self,
        agents: list[str],
        cells: list,
        steps: list[int],
        reached: list[bool],
        collided: list[int],
        rewards: list[float],
        goals: list | None = None,
        goals_reached: list[int] | None = None,
        goal_issued: list[int] | None = None,
        goal_lb: list[int] | None = None,
    ) -> None:
        """``record`` from per-robot lists (what the infos and rewards hold, in the order of
        ``agents``, the robots that acted): a stacked play writes them from the worlds' arrays
        without building the info dicts. The lifelong lists are read in a lifelong episode
        only."""
        self.length += 1
        robots = self.robots
        lifelong = self.lifelong
        for k, agent in enumerate(agents):
            robot = robots[agent]
            robot.rewards.append(float(rewards[k]))
            self._record_robot(
                robot,
                cells[k],
                steps[k],
                reached[k],
                collided[k],
                goals[k] if lifelong else None,
                goals_reached[k] if lifelong else 0,
                goal_issued[k] if lifelong else 0,
                goal_lb[k] if lifelong else 0,
            )

    def _record_robot(
        self,
        robot: RobotTrace,
        cell: Any,
        steps: int,
        reached: bool,
        collided: int,
        goal: Any,
        goals_reached: int,
        goal_issued: int,
        goal_lb: int,
    ) -> None:
        robot.cells.append(tuple(cell))
        robot.steps = int(steps)
        robot.reached = bool(reached)
        if goal is not None:  # lifelong
            robot.goal_cells.append(tuple(goal))
            if int(goals_reached) > robot.goals_reached:
                # It reached the goal it had (issued at goal_issued, bound goal_lb).
                robot.services.append((self.length - robot.goal_issued, robot.goal_lb))
                robot.arrival_steps.append(self.length)
                robot.goals_reached = int(goals_reached)
                robot.goal_issued = int(goal_issued)
                robot.goal_lb = int(goal_lb)
        kind = int(collided)  # a code: 0 none, else an index into COLLISION_KINDS
        if kind:
            robot.collisions[COLLISION_KINDS[kind]] += 1

    def set_solver_stats(self, record: SolverRecord) -> None:
        """What a joint MAPF solver reported for this episode (all its calls together)."""
        self.solver = record

    def set_planner_stats(self, agent: str, expansions: int, replans: int, bypasses: int) -> None:
        """Cumulative planner counters of one robot (0 for learned policies)."""
        robot = self.robots[agent]
        robot.expansions, robot.replans, robot.bypasses = expansions, replans, bypasses


@dataclass(frozen=True)
class RobotMetrics:
    """Per-robot metrics of one episode (``docs/rules.md``, "Metrics")."""

    agent: str
    reached: bool
    steps: int
    arrival: int
    path_length: int
    optimal_length: int
    path_ratio: float
    collisions_wall: int
    collisions_obstacle: int
    collisions_robot: int
    cells_visited: int
    cells_searched: int
    expansions: int
    replans: int
    bypasses: int
    decision_ms: float

    def as_dict(self) -> dict[str, Any]:
        return _flat_dict(self)


@dataclass(frozen=True)
class EpisodeMetrics:
    """Per-episode metrics (``docs/rules.md``, "Metrics").

    ``search_range`` is the number of distinct cells in the union over robots of what the method
    searched and where the robots went; ``search_range_planner`` and ``search_range_visited`` are
    the two parts (a planner's expanded cells, the robots' visited cells). ``mean_path_length``
    is over the robots that reached their goal (NaN if none did).
    """

    success: bool
    reached_fraction: float
    makespan: int
    sum_of_costs: int
    search_range: int
    search_range_planner: int
    search_range_visited: int
    mean_path_length: float
    collisions_wall: int
    collisions_obstacle: int
    collisions_robot: int
    expansions: int
    replans: int
    bypasses: int
    decision_ms: float
    length: int
    soc_over_lb: float = math.nan
    solver_solved: bool | None = None
    solver_ms: float | None = None
    solver_nodes: int = 0
    solver_planned_soc: float | None = None
    throughput: float | None = None
    goals_per_robot: float | None = None
    service_time: float | None = None
    service_lb: float | None = None
    service_time_all: float | None = None
    service_lb_all: float | None = None
    open_goals: int | None = None
    open_age: float | None = None
    robots_no_goal: int | None = None
    throughput_min_window: float | None = None
    throughput_last_window: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return _flat_dict(self)


def arrival_time(robot: RobotTrace) -> int:
    """MAPF cost of a robot: the step from which it stays on its goal (later waits not counted);
    its number of steps if it never arrives."""
    if not robot.reached:
        return robot.steps
    t = len(robot.cells) - 1
    while t > 0 and robot.cells[t - 1] == robot.goal:
        t -= 1
    return t


def robot_metrics(trace: EpisodeTrace) -> list[RobotMetrics]:
    """Per-robot rows: ``path_length`` counts moves (waits excluded), ``path_ratio`` is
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
                arrival=arrival_time(robot),
                path_length=moves,
                optimal_length=robot.optimal_length,
                path_ratio=ratio,
                collisions_wall=robot.collisions["wall"],
                collisions_obstacle=robot.collisions["obstacle"],
                collisions_robot=robot.collisions["robot"],
                cells_visited=len(set(robot.cells)),
                cells_searched=int(np.count_nonzero(_cell_mask(_stacked(robot.searched_per_step)))),
                expansions=robot.expansions,
                replans=robot.replans,
                bypasses=robot.bypasses,
                decision_ms=robot.decision_s * 1e3,
            )
        )
    return rows


def _mean_arrived_path(rows: list[RobotMetrics]) -> float:
    lengths = [m.path_length for m in rows if m.reached]
    return float(np.mean(lengths)) if lengths else math.nan


def episode_metrics(trace: EpisodeTrace) -> EpisodeMetrics:
    """Episode row: success, makespan and sum of costs (MAPF), and the search range.

    ``soc_over_lb`` is the sum of costs over the sum of the robots' L* (a robot that never
    arrives costs its steps, ``max_steps`` when the episode is truncated). The ``solver_*``
    columns hold a joint solver's record (``SolverRecord``), None (null in results files) for
    other methods.

    ``mean_path_length`` is the mean ``path_length`` of the robots that reached their goal
    (NaN if none did), as in the study's Table 2.

    Lifelong episodes (``on_goal="next"``) also get ``throughput`` (goals reached per step,
    all robots together), ``goals_per_robot``, and over the goals reached, ``service_time``
    (mean steps from a goal's issue to its arrival) and ``service_lb`` (the mean of their lower
    bounds, the BFS distance from the robot's cell at issue). Goals still open at the end are
    not in the service means (NaN if no goal was reached). These are None (null in results
    files) for other episodes.
    """
    robots = list(trace.robots.values())
    rows = robot_metrics(trace)
    # One pass over every robot's searched cells (robot_metrics counted each robot's own).
    # Counted on masks over one bounding box: no set of cells is built.
    searched_cells = _stacked([cells for r in robots for cells in r.searched_per_step])
    visited_cells = np.array([c for r in robots for c in r.cells], dtype=np.int64).reshape(-1, 2)
    box = _bounding_box(np.concatenate([searched_cells, visited_cells]))
    planner, visited = _cell_mask(searched_cells, box), _cell_mask(visited_cells, box)
    lower_bound = sum(r.optimal_length for r in robots)
    sum_of_costs = sum(m.arrival for m in rows)
    solver = trace.solver
    lifelong = {}
    if trace.lifelong:
        goals = sum(r.goals_reached for r in robots)
        services = [s for r in robots for s in r.services]
        # Every robot's current goal is still open at the end: counted at its age then.
        opened = [(trace.length - r.goal_issued, r.goal_lb) for r in robots]
        every = services + opened
        curve = throughput_curve(trace, THROUGHPUT_WINDOW)
        lifelong = {
            "throughput": goals / trace.length if trace.length else math.nan,
            "goals_per_robot": goals / len(robots),
            "service_time": float(np.mean([s for s, _ in services])) if services else math.nan,
            "service_lb": float(np.mean([b for _, b in services])) if services else math.nan,
            "service_time_all": float(np.mean([s for s, _ in every])),
            "service_lb_all": float(np.mean([b for _, b in every])),
            "open_goals": len(opened),
            "open_age": float(np.mean([s for s, _ in opened])),
            "robots_no_goal": sum(r.goals_reached == 0 for r in robots),
            "throughput_min_window": float(curve.min()) if curve.size else math.nan,
            "throughput_last_window": float(curve[-1]) if curve.size else math.nan,
        }
    return EpisodeMetrics(
        success=all(r.reached for r in robots),
        reached_fraction=sum(r.reached for r in robots) / len(robots),
        makespan=max(m.arrival for m in rows),
        sum_of_costs=sum_of_costs,
        search_range=int(np.count_nonzero(planner | visited)),
        search_range_planner=int(np.count_nonzero(planner)),
        search_range_visited=int(np.count_nonzero(visited)),
        mean_path_length=_mean_arrived_path(rows),
        collisions_wall=sum(m.collisions_wall for m in rows),
        collisions_obstacle=sum(m.collisions_obstacle for m in rows),
        collisions_robot=sum(m.collisions_robot for m in rows),
        expansions=sum(m.expansions for m in rows),
        replans=sum(m.replans for m in rows),
        bypasses=sum(m.bypasses for m in rows),
        decision_ms=sum(m.decision_ms for m in rows),
        length=trace.length,
        soc_over_lb=sum_of_costs / lower_bound if lower_bound else math.nan,
        solver_solved=None if solver is None else solver.solved,
        solver_ms=None if solver is None else solver.runtime_s * 1e3,
        solver_nodes=0 if solver is None else solver.nodes,
        solver_planned_soc=(
            None if solver is None or math.isnan(solver.planned_soc) else solver.planned_soc
        ),
        **lifelong,
    )


#: Steps per window of ``throughput_curve`` in the episode rows (the lowest and the last).
THROUGHPUT_WINDOW = 32


def throughput_curve(trace: EpisodeTrace, window: int = THROUGHPUT_WINDOW) -> np.ndarray:
    """Lifelong: goals reached per step in consecutive windows of ``window`` steps (the
    congestion curve of one episode; a trailing part shorter than the window is left out,
    and an episode shorter than one window is one window of its own length)."""
    arrivals = np.zeros(trace.length, dtype=np.int64)
    for robot in trace.robots.values():
        for step in robot.arrival_steps:
            arrivals[step - 1] += 1
    if trace.length == 0:
        return np.zeros(0)
    if trace.length < window:
        return np.array([arrivals.sum() / trace.length])
    whole = trace.length // window * window
    return arrivals[:whole].reshape(-1, window).sum(axis=1) / window


def search_area_by_step(trace: EpisodeTrace) -> list[np.ndarray]:
    """Cells that join the search area (planner-searched or visited) at each step ``0..T``.

    Their total count is the episode's ``search_range``; recordings and figures draw them.
    """
    seen: set[tuple[int, int]] = set()
    new_by_step: list[np.ndarray] = []
    for t in range(trace.length + 1):
        fresh = []
        for robot in trace.robots.values():
            candidates = []
            if t < len(robot.cells):
                candidates.append(robot.cells[t])
            if t < len(robot.searched_per_step):
                candidates.extend(map(tuple, robot.searched_per_step[t].tolist()))
            for cell in candidates:
                if cell not in seen:
                    seen.add(cell)
                    fresh.append(cell)
        new_by_step.append(np.array(fresh, dtype=np.int64).reshape(-1, 2))
    return new_by_step


def format_robot_metrics(rows: list[RobotMetrics]) -> str:
    """A plain-text table of per-robot metrics."""
    header = (
        f"{'agent':<10}{'reached':>8}{'steps':>7}{'path':>6}{'L*':>5}{'ratio':>7}"
        f"{'c_wall':>8}{'c_obst':>8}{'c_robot':>8}{'visited':>8}{'expand':>8}{'replan':>7}"
    )
    lines = [header]
    for m in rows:
        ratio = "-" if math.isnan(m.path_ratio) else f"{m.path_ratio:.2f}"
        lines.append(
            f"{m.agent:<10}{m.reached!s:>8}{m.steps:>7}{m.path_length:>6}{m.optimal_length:>5}"
            f"{ratio:>7}{m.collisions_wall:>8}{m.collisions_obstacle:>8}"
            f"{m.collisions_robot:>8}{m.cells_visited:>8}{m.expansions:>8}{m.replans:>7}"
        )
    return "\n".join(lines)


def situation_classes(
    has_obstacles: np.ndarray,
    learned_mean_path: np.ndarray,
    planner_mean_path: np.ndarray,
    learned_search_range: np.ndarray,
    planner_search_range: np.ndarray,
) -> np.ndarray:
    """The study's situation class (its Table 3) of paired learned-vs-planner episodes.

    Per pair: 3 if the map has no obstacles; else 4 if the mean path lengths (over arrived
    robots) are equal; else 1 if the learned search range is below 90% of the planner's;
    else 2. Mean paths that are NaN (no robot arrived) are never equal.
    """
    has_obstacles = np.asarray(has_obstacles, dtype=bool)
    same_path = np.isclose(
        np.asarray(learned_mean_path, dtype=float),
        np.asarray(planner_mean_path, dtype=float),
        rtol=1e-9,
        atol=0.0,
    )
    smaller = np.asarray(learned_search_range, dtype=float) < 0.9 * np.asarray(
        planner_search_range, dtype=float
    )
    return np.where(~has_obstacles, 3, np.where(same_path, 4, np.where(smaller, 1, 2))).astype(
        np.int64
    )


def situation_class(map_has_obstacles: bool, learned: EpisodeMetrics, astar: EpisodeMetrics) -> int:
    """``situation_classes`` of one paired learned-vs-A* episode."""
    return int(
        situation_classes(
            np.array([map_has_obstacles]),
            np.array([learned.mean_path_length]),
            np.array([astar.mean_path_length]),
            np.array([learned.search_range]),
            np.array([astar.search_range]),
        )[0]
    )
