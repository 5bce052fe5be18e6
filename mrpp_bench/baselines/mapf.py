"""MAPF solvers as methods: joint plans made at reset and followed under the env's rules, and
PIBT run online.

Methods (``make_policy(name)`` or ``--method NAME``):

- ``lacam``: LaCAM with the compiled PIBT as its configuration generator
  (``mrpp_bench.baselines.lacam``); plans under the env's own ``on_goal`` rule.
- ``lacam_star``: LaCAM*, the same search refined after its first plan for the rest of its step
  budget; optimal under the env's rules when the search runs out first.
- ``pibt``: PIBT online, one joint step a decision (``mrpp_bench.baselines.pibt``); on maps with
  moving obstacles the cells they occupy or may enter next are blocked for that step. It applies
  to every id.
- ``cbs``: pymapf's Conflict-Based Search, optimal in sum of costs (classical MAPF); for small
  instances, bounded by ``time_limit`` and ``max_expansions``.
- ``lns``: pymapf's MAPF-LNS: a PIBT plan improved by large neighbourhood search for at most
  ``iterations`` rounds or ``time_limit`` seconds.
- ``pymapf_lacam`` and ``pymapf_pibt``: pymapf's own LaCAM and PIBT (pure Python), kept as the
  references the compiled ones were checked against.

A joint plan is made at reset on the static map and followed move by move. A solver that finds
no plan within its limits is a recorded failure: its robots wait for the rest of the episode and
the episode's ``solver_solved`` is False (with the time it spent), never an exception. pymapf's
solvers plan classical MAPF, where a robot may pass over its own goal before it settles there;
the env ends a robot's episode at its first arrival (``on_goal="stay"`` leaves it there as an
obstacle), so such a plan can go off schedule: then the live robots plan again from where they
are, with finished ``stay`` robots as obstacles (a replan, at most ``max_replans``). The
one-shot solvers refuse maps with moving obstacles (``applies_to`` says why and names the
methods that apply): a plan made once cannot see them.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import signal
import threading
import time
from typing import Any

import numpy as np

from mrpp_bench.baselines.base import Policy, move_to_action, moves_to_actions
from mrpp_bench.baselines.classical import (
    GuidedPIBT,
    OnlinePIBT,
    lacam_classical,
    lacam_star_classical,
    moving_obstacle_flags,
    warm_kernels,
)
from mrpp_bench.baselines.lacam import MAPFPlan, lacam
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
from mrpp_bench.baselines.plans import sum_of_costs
from mrpp_bench.core.metrics import SolverRecord

#: The methods that play maps with moving obstacles, for the one-shot solvers' refusal.
DYNAMIC_METHODS = ("pibt", "astar", "dstar_lite", "prioritized")
#: The methods that follow new goals, for the one-shot solvers' refusal on lifelong ids.
LIFELONG_METHODS = ("pibt", "guided_pibt", "windowed", "prioritized", "astar", "dstar_lite")


def _count(name: str, value: Any) -> int:
    """``value`` as a whole number >= 0, or a ``ValueError`` naming the option."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be a whole number >= 0, got {value!r}")
    return value


def _seconds(name: str, value: Any) -> float:
    """``value`` as seconds >= 0, or a ``ValueError`` naming the option."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0:
        raise ValueError(f"{name} must be a number of seconds >= 0, got {value!r}")
    return float(value)


def _cells(infos: dict[str, dict], agents: list[str], key: str) -> np.ndarray:
    """``int64 (n, 2)``: the ``(row, col)`` of ``infos[agent][key]`` for each agent (one flat
    pass: ``np.array`` of a list of tuples costs several times more with hundreds of robots)."""
    flat = itertools.chain.from_iterable(infos[a][key] for a in agents)
    return np.fromiter(flat, dtype=np.int64, count=2 * len(agents)).reshape(-1, 2)


class _MAPFPolicy(Policy):
    """Shared parts: the env's action set, the solver record, the refusal on moving maps."""

    name = "mapf"
    reads_observations = False  # they read the env's world and the infos
    #: Whether the method plans once (and so cannot see moving obstacles).
    one_shot = True

    @classmethod
    def applies_to(cls, config: Any) -> str | None:
        """Why this method cannot play ``config`` (an ``EnvConfig``), or None if it can."""
        if cls.one_shot and config.on_goal == "next":
            return (
                f"{cls.name} plans once at reset for the robots' first goals, and "
                "on_goal='next' gives each robot a new goal on arrival; on lifelong ids use "
                f"{', '.join(LIFELONG_METHODS)}"
            )
        if cls.one_shot and config.moving_range[1] > 0:
            return (
                f"{cls.name} plans once at reset on the static map and cannot see moving "
                f"obstacles (num_moving={config.num_moving!r}); on maps with moving obstacles "
                f"use {', '.join(DYNAMIC_METHODS)}"
            )
        return None

    def _start(self, env: Any, infos: dict[str, dict]) -> None:
        reason = self.applies_to(env.unwrapped.config)
        if reason is not None:
            raise ValueError(reason)
        Policy.reset(self, env, {}, infos)
        config = env.unwrapped.config
        self._env = env
        self._action_set = config.action_set
        self._remove = config.on_goal == "remove"
        # Parking (on_goal="stay"): finished robots are obstacles for good.
        self._parks = config.on_goal == "stay"
        # Classical MAPF (on_goal="nothing"): nobody finishes before everyone stands on a goal.
        self._classical = config.on_goal == "nothing"
        self._static = env.state()[0] > 0
        self._runtime = 0.0
        self._nodes = 0
        self._calls = 0
        self._solved = True
        self._planned_soc = math.nan

    @property
    def solver_record(self) -> SolverRecord:
        """The episode's solver record (see ``mrpp_bench.core.metrics.SolverRecord``)."""
        return SolverRecord(
            self._solved, self._runtime, self._nodes, self._calls, self._planned_soc
        )

    def _actions(self, infos: dict[str, dict], targets: dict[str, tuple[int, int]]):
        return {
            agent: move_to_action(
                infos[agent]["cell"], target, infos[agent]["heading"], self._action_set
            )
            for agent, target in targets.items()
        }


class _OneShotPolicy(_MAPFPolicy):
    """Plan every robot at reset, follow the plan; replan from the current state when off it."""

    #: Plans made after the first one before the episode is given up as a failure.
    max_replans = 8

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        self._start(env, infos)
        self._seed = 0 if seed is None else int(seed)
        if self._classical:
            warm_kernels()  # a first call's compile is not the solver's time
        self._plan(infos, list(infos))

    def _search(
        self, obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray
    ) -> tuple[np.ndarray | None, int, float]:
        """``(paths (T+1, n, 2) or None, nodes, planned sum of costs)`` for one instance."""
        raise NotImplementedError

    def _plan(self, infos: dict[str, dict], agents: list[str]) -> None:
        obstacles = self._static.copy()
        if self._parks:  # finished robots stay on their goals as obstacles
            for agent, info in infos.items():
                if agent not in agents:
                    obstacles[tuple(info["cell"])] = True
        starts = np.array([infos[a]["cell"] for a in agents], dtype=np.int64).reshape(-1, 2)
        goals = _cells(infos, agents, "goal")
        begin = time.perf_counter()
        paths, nodes, soc = self._search(obstacles, starts, goals)
        self._runtime += time.perf_counter() - begin
        self._nodes += nodes
        self._calls += 1
        if self._calls == 1:
            self._planned_soc = soc
        self._t = 0
        self._agents = agents
        self._paths = paths
        self._solved = paths is not None

    def _scheduled(self, k: int, t: int) -> tuple[int, int]:
        paths = self._paths
        r, c = paths[min(t, len(paths) - 1), k]
        return (int(r), int(c))

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        agents = list(self._env.agents)
        if self._paths is None:  # no plan: the robots wait
            return self._actions(infos, {a: infos[a]["cell"] for a in agents})
        index = {agent: k for k, agent in enumerate(self._agents)}
        off = any(self._scheduled(index[a], self._t) != tuple(infos[a]["cell"]) for a in agents)
        if not off and self._parks and len(agents) < len(self._agents):
            # A robot the env parked on its goal before its plan settles it there (a classical
            # plan passing it over its goal) would be run into: plan again around it now.
            live = set(agents)
            paths = self._paths
            off = any(
                (paths[self._t :, k] != paths[min(self._t, len(paths) - 1), k]).any()
                for k, agent in enumerate(self._agents)
                if agent not in live
            )
        if off:
            if self._calls > self.max_replans:
                self._paths = None
                self._solved = False
                return self._actions(infos, {a: infos[a]["cell"] for a in agents})
            for agent in agents:
                self.stats[agent].replans += 1
            self._plan(infos, agents)
            return self.act(observations, infos)
        targets = {a: self._scheduled(index[a], self._t + 1) for a in agents}
        self._t += 1
        return self._actions(infos, targets)


class LaCAMPolicy(_OneShotPolicy):
    """LaCAM under the env's rules (``mrpp_bench.baselines.lacam``).

    Args:
        max_iterations: Search steps (PIBT calls) before the search gives up (deterministic).
        time_limit: Seconds before it gives up (a safety net; wall clock).
        restarts: Searches with different tie-breaking in that one budget, the cheapest plan
            kept (``lacam@restarts=32``; LaCAM3's restarts); 1, the default, is LaCAM.
    """

    name = "lacam"
    #: LaCAM* (``LaCAMStarPolicy``): refine the first plan with the rest of the budget.
    refine = False

    def __init__(
        self, max_iterations: int = 20_000, time_limit: float = 30.0, restarts: int = 1
    ) -> None:
        super().__init__()
        self.max_iterations = _count("max_iterations", max_iterations)
        self.time_limit = _seconds("time_limit", time_limit)
        if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 1:
            raise ValueError(f"restarts must be a whole number >= 1 (1: LaCAM), got {restarts!r}")
        if self.refine and restarts != 1:
            raise ValueError(
                f"{self.name} spends its whole step budget in one search, so restarts="
                f"{restarts!r} would never run: drop it, or use lacam@restarts={restarts!r}"
            )
        self.restarts = restarts

    def _search(self, obstacles, starts, goals):
        if self._classical:
            plan = self._classical_search(obstacles, starts, goals)
            if not plan.solved:
                return None, plan.nodes, math.nan
            return plan.paths, plan.nodes, float(sum_of_costs(plan.paths, goals))
        plan: MAPFPlan = lacam(
            obstacles,
            starts,
            goals,
            remove_on_goal=self._remove,
            max_iterations=self.max_iterations,
            time_limit=self.time_limit,
            seed=self._seed,
            refine=self.refine,
            restarts=self.restarts,
        )
        if not plan.solved:
            return None, plan.nodes, math.nan
        return plan.paths, plan.nodes, float(sum_of_costs(plan.paths, goals))

    def _classical_search(self, obstacles, starts, goals) -> MAPFPlan:
        """Classical MAPF (``on_goal="nothing"``): the compiled LaCAM of
        ``mrpp_bench.baselines.classical`` (restarts: the cheapest of several seeds in the
        one budget), or LaCAM* over configurations and settled robots (``refine``)."""
        if self.refine:
            return lacam_star_classical(
                obstacles,
                starts,
                goals,
                max_iterations=self.max_iterations,
                time_limit=self.time_limit,
                seed=self._seed,
            )
        begin = time.perf_counter()
        best: MAPFPlan | None = None
        best_cost = 0
        first: MAPFPlan | None = None
        nodes = 0
        for k in range(self.restarts):
            left = self.time_limit - (time.perf_counter() - begin)
            if k > 0 and left <= 0:
                break
            plan = lacam_classical(
                obstacles,
                starts,
                goals,
                max_iterations=self.max_iterations,
                time_limit=left,
                seed=self._seed if k == 0 else self._seed * 7919 + k,
            )
            first = first or plan
            nodes += plan.nodes
            if plan.solved:
                cost = sum_of_costs(plan.paths, goals)
                if best is None or cost < best_cost:
                    best, best_cost = plan, cost
            if not plan.solved and "exhausted" in plan.reason:
                break  # no plan exists: other seeds cannot find one
        chosen = best or first
        return MAPFPlan(
            chosen.paths, chosen.solved, nodes, time.perf_counter() - begin, chosen.reason
        )


class LaCAMStarPolicy(LaCAMPolicy):
    """LaCAM* under the env's rules: LaCAM's search goes on after its first plan, refining it,
    until ``max_iterations`` search steps (or ``time_limit``) are spent or the search proves
    its plan optimal (``mrpp_bench.baselines.lacam``, ``refine=True``). Same options as
    ``lacam`` but ``restarts`` (refused: it uses its whole step budget unless the search runs
    out first, which leaves none to restart with).
    """

    name = "lacam_star"
    refine = True


class PymapfPolicy(_OneShotPolicy):
    """A pymapf solver (``pymapf.solve(problem, algorithm, **options)``) as a method.

    Args:
        algorithm: pymapf's solver name (``cbs``, ``lns``, ``lacam``, ``pibt``, ...).
        label: The method's name in results.
        **options: The solver's own options (``time_limit``, ``max_expansions``, ...).
    """

    def __init__(self, algorithm: str, label: str, **options: Any) -> None:
        import pymapf

        super().__init__()
        self.algorithm = algorithm
        self.name = label
        for key in ("time_limit",):
            if options.get(key) is not None:
                options[key] = _seconds(key, options[key])
        for key in ("max_expansions", "iterations", "max_timestep", "neighborhood_size"):
            if options.get(key) is not None:
                options[key] = _count(key, options[key])
        self.options = options
        pymapf.get_solver(algorithm, **options)  # a wrong option fails here, not mid-episode

    def _search(self, obstacles, starts, goals):
        return pymapf_plan(self.algorithm, obstacles, starts, goals, self.options, self._seed)


def pymapf_plan(
    algorithm: str,
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    options: dict[str, Any],
    seed: int = 0,
) -> tuple[np.ndarray | None, int, float]:
    """A pymapf solver's plan for one instance: ``(paths (T+1, n, 2) or None, expansions, its
    sum of costs)``, stopped at ``options["time_limit"]`` (``_deadline``; LNS keeps the best
    plan it reported by then)."""
    import pymapf

    n = len(starts)
    if n == 0:
        return np.zeros((1, 0, 2), dtype=np.int64), 0, 0.0
    grid = pymapf.GridMap(obstacles.astype(np.uint8).tolist())
    agents = [
        pymapf.Agent(f"r{k}", tuple(starts[k].tolist()), tuple(goals[k].tolist())) for k in range(n)
    ]
    problem = pymapf.MAPFProblem(grid, agents)
    options = dict(options)
    if algorithm != "cbs":  # pymapf's randomised solvers take a seed
        options.setdefault("seed", seed)
    limit = options.get("time_limit")
    latest: list[dict] = []  # LNS: the best plan so far, from its events
    if algorithm == "lns" and limit is not None:
        # pymapf's LNS checks its clock between repairs only and gives its initial solver
        # that solver's own default budget: bound the initial plan to half the limit.
        options.setdefault("initial_kwargs", {"time_limit": 0.5 * limit})

    def keep(event: Any) -> None:
        paths = event.payload.get("paths")
        if paths:
            latest[:] = [paths]

    observer = keep if algorithm == "lns" else None  # events cost time: LNS only
    try:
        with _deadline(limit):
            solution = pymapf.solve(problem, algorithm, observer=observer, **options)
    except _OutOfTime:
        solution = None
        if latest:  # an anytime solver's best plan when the clock ran out
            solution = pymapf.Solution(paths=latest[0], algorithm=algorithm)
    if solution is None or not solution.is_valid():
        return None, 0 if solution is None else solution.expansions, math.nan
    horizon = max(len(path) for path in solution.paths.values())
    paths = np.empty((horizon, n, 2), dtype=np.int64)
    for k in range(n):
        path = solution.paths[f"r{k}"]
        padded = path + [path[-1]] * (horizon - len(path))
        paths[:, k] = np.array(padded, dtype=np.int64)
    return paths, int(solution.expansions), float(solution.sum_of_costs)


class PIBTPolicy(_MAPFPolicy):
    """PIBT online: every step, one PIBT step for the live robots.

    Where robots never leave the grid (classical MAPF, ``on_goal="nothing"``, and lifelong
    play, ``"next"``) it is ``mrpp_bench.baselines.classical.OnlinePIBT``: LaCAM3's swap, one
    distance table per robot at reset and one per new goal, never one per arrival of another
    robot; a moving obstacle's cell (and under ``bounce`` its next cell) is never entered, a
    robot may step next to a random-walk obstacle but nobody follows it there, so none is ever
    run into. Elsewhere (``remove``, ``stay``) it is the PIBT step of
    ``mrpp_bench.baselines.pibt``: robots finished under ``on_goal="stay"`` are obstacles (their
    distance tables are recomputed when one finishes) and the cells moving obstacles hold or
    may enter next are blocked for the step. Ties between cells at equal distance are broken by
    keys drawn from the reset seed.
    """

    name = "pibt"
    one_shot = False
    #: The stepper on ids where robots never leave the grid.
    online_class: type = OnlinePIBT

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        self._start(env, infos)
        self._solved = None  # not a plan: success is the episode's own
        self._rng = np.random.default_rng(seed)
        self._agents = list(infos)
        self._index = {agent: k for k, agent in enumerate(self._agents)}
        height, width = self._static.shape
        self._width = width
        self._goals = np.array([infos[a]["goal"] for a in self._agents], dtype=np.int64)
        self._goal_flat = self._goals[:, 0] * width + self._goals[:, 1]
        self._finished: frozenset[str] = frozenset()
        self._lifelong = env.unwrapped.config.on_goal == "next"
        begin = time.perf_counter()
        self._online: OnlinePIBT | None = None
        if self._lifelong or self._classical:
            starts = _cells(infos, self._agents, "cell")
            self._online = self.online_class(self._static, self._goals, starts, seed=seed)
            self._runtime += time.perf_counter() - begin
            return
        self._tables(self._static)
        starts = np.array([infos[a]["cell"] for a in self._agents], dtype=np.int64)
        start_flat = starts[:, 0] * width + starts[:, 1]
        self._prio = initial_priorities(self._dist[np.arange(len(starts)), start_flat])
        self._occ_now = np.full(height * width, -1, dtype=np.int64)
        self._occ_nxt = np.full(height * width, -1, dtype=np.int64)
        self._runtime += time.perf_counter() - begin

    def _follow_new_goals(self, agents: list[str], rows: np.ndarray, infos: dict[str, dict]):
        """Robots given a new goal (``on_goal="next"``) get its distance table."""
        goals = _cells(infos, agents, "goal")
        flat = goals[:, 0] * self._width + goals[:, 1]
        changed = flat != self._goal_flat[rows]
        if changed.any():
            k = rows[changed]
            self._goals[k] = goals[changed]
            self._goal_flat[k] = flat[changed]
            distance_rows(self._nbr, flat[changed], k, self._dist)

    def _tables(self, obstacles: np.ndarray) -> None:
        self._nbr = neighbour_table(obstacles)
        self._dist = distance_tables(obstacles, self._goals)
        self._blocked_static = obstacles.ravel().copy()

    def _act_online(self, infos: dict[str, dict]) -> dict[str, int]:
        """``OnlinePIBT``'s step for every robot (they all stay on the grid)."""
        begin = time.perf_counter()
        online = self._online
        agents = list(self._env.agents)
        world = self._env.unwrapped.world
        if self._lifelong:
            online.set_goals(world.goals, world.positions)
        blocked, risky = moving_obstacle_flags(world)
        cells = world.positions
        nxt = online.step(cells, frozen=~world.live, blocked=blocked, risky=risky)
        self._nodes += 1
        rows = np.array([self._index[a] for a in agents], dtype=np.int64)
        if self._action_set == "relative":
            headings = world.headings[rows]
        else:
            headings = np.zeros(len(agents), dtype=np.int64)
        actions = moves_to_actions(cells[rows], nxt[rows], headings, self._action_set)
        self._runtime += time.perf_counter() - begin
        return dict(zip(agents, actions.tolist(), strict=True))

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        if self._online is not None:
            return self._act_online(infos)
        begin = time.perf_counter()
        agents = list(self._env.agents)
        if self._parks:
            finished = frozenset(self._agents) - frozenset(agents)
            if finished != self._finished:  # robots that stay on their goals are walls now
                self._finished = finished
                walls = self._static.copy()
                for agent in finished:
                    walls[tuple(infos[agent]["cell"])] = True
                self._tables(walls)
        width = self._width
        rows = np.array([self._index[a] for a in agents], dtype=np.int64)
        if self._lifelong:
            self._follow_new_goals(agents, rows, infos)
        cells = _cells(infos, agents, "cell")
        now = cells[:, 0] * width + cells[:, 1]
        blocked = self._blocked_static.copy()
        moving = np.argwhere(self._env.state()[1] > 0)
        if len(moving):
            height = self._static.shape[0]
            for dr, dc in ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)):
                rr, cc = moving[:, 0] + dr, moving[:, 1] + dc
                inside = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width)
                blocked[rr[inside] * width + cc[inside]] = True
        order = step_order(self._prio[rows])
        tie = self._rng.random(blocked.size)
        none = np.zeros(0, dtype=np.int64)
        nxt = pibt_step(
            now,
            order,
            rows,
            self._dist,
            self._nbr,
            blocked,
            tie,
            none,
            none,
            self._occ_now,
            self._occ_nxt,
            NO_AVOID,
        )
        at_goal = np.zeros(len(self._agents), dtype=bool)
        at_goal[rows] = nxt == self._goal_flat[rows]
        self._prio[rows] = update_priorities(self._prio[rows], at_goal[rows])
        self._nodes += 1
        targets = np.stack(np.divmod(nxt, width), axis=1)
        if self._action_set == "relative":
            headings = np.array([infos[a]["heading"] for a in agents], dtype=np.int64)
        else:
            headings = np.zeros(len(agents), dtype=np.int64)
        actions = moves_to_actions(cells, targets, headings, self._action_set)
        self._runtime += time.perf_counter() - begin
        return dict(zip(agents, actions.tolist(), strict=True))

    @property
    def solver_record(self) -> SolverRecord:
        return SolverRecord(None, self._runtime, self._nodes, self._nodes, math.nan)


class _OutOfTime(BaseException):
    """A pymapf solver ran past its ``time_limit`` (raised by ``_deadline``'s alarm). A
    ``BaseException``, as ``KeyboardInterrupt`` is: code that catches ``Exception`` (pymapf's
    own) cannot swallow it."""


@contextlib.contextmanager
def _deadline(seconds: float | None):
    """Stop the code inside after ``seconds`` (wall clock) with ``_OutOfTime``: pymapf's
    solvers check their clocks only between their own steps, which can each take longer
    than the whole limit. Needs the main thread (a signal); elsewhere the solvers' own checks
    are all there is."""
    usable = (
        seconds is not None
        and seconds > 0
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return

    def ring(signum: int, frame: Any) -> None:
        raise _OutOfTime

    previous = signal.signal(signal.SIGALRM, ring)
    # Again every 0.5 s after the first: one that lands where it cannot be raised is not lost.
    signal.setitimer(signal.ITIMER_REAL, seconds, 0.5)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class GuidedPIBTPolicy(PIBTPolicy):
    """PIBT online with traffic-aware guidance (``mrpp_bench.baselines.classical.GuidedPIBT``):
    each robot follows a guide path chosen, when it gets its goal, to keep clear of the
    others' guide paths in the opposite direction and of crowded cells, instead of its
    shortest path. For lifelong and classical MAPF ids (robots never leave the grid)."""

    name = "guided_pibt"
    online_class = GuidedPIBT

    @classmethod
    def applies_to(cls, config: Any) -> str | None:
        if config.on_goal not in ("next", "nothing"):
            return (
                f"guided_pibt plays ids where robots stay on the grid (lifelong, classical "
                f"MAPF), not on_goal={config.on_goal!r}; use pibt there"
            )
        return None

    def reset(self, env: Any, observations: Any, infos: dict, seed: int | None = None) -> None:
        reason = self.applies_to(env.unwrapped.config)
        if reason is not None:
            raise ValueError(reason)
        super().reset(env, observations, infos, seed)


def _pymapf(algorithm: str, label: str, **defaults: Any) -> type:
    """A pymapf solver as a method class that takes no required arguments."""

    class _Method(PymapfPolicy):
        __doc__ = f"pymapf's {algorithm!r} as the method {label!r} (defaults {defaults})."
        name = label

        def __init__(self, **options: Any) -> None:
            super().__init__(algorithm, label, **(defaults | options))

    _Method.__name__ = _Method.__qualname__ = f"Pymapf{label.title().replace('_', '')}Policy"
    return _Method


CBSPolicy = _pymapf("cbs", "cbs", time_limit=10.0, max_expansions=20_000)
LNSPolicy = _pymapf("lns", "lns", time_limit=5.0, iterations=50, initial="lacam")
PymapfLaCAMPolicy = _pymapf("lacam", "pymapf_lacam", time_limit=30.0)
PymapfPIBTPolicy = _pymapf("pibt", "pymapf_pibt", time_limit=30.0)

MAPF_POLICIES: dict[str, type] = {
    "lacam": LaCAMPolicy,
    "lacam_star": LaCAMStarPolicy,
    "pibt": PIBTPolicy,
    "guided_pibt": GuidedPIBTPolicy,
    "cbs": CBSPolicy,
    "lns": LNSPolicy,
    "pymapf_lacam": PymapfLaCAMPolicy,
    "pymapf_pibt": PymapfPIBTPolicy,
}
