"""Planners as policies, with the interface learned agents share: ``reset`` then ``act``.

A policy is reset on an episode (the env, its first observations and infos, and a seed), then
``act(observations, infos)`` returns one action per live robot. After each ``act``,
``searched[agent]`` holds the cells the robot's planner expanded in that call (for metrics and
recordings) and ``stats[agent]`` the cumulative ``expansions``, ``replans`` and ``bypasses``.

Planners read the world through the env's public ``state()`` image (static obstacles, moving
obstacles, robots) and the ``info`` dicts (cells, goals, headings); they work with either action
set.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mrpp_bench.baselines.base import NO_CELLS, Policy
from mrpp_bench.baselines.dstar_lite import DStarLite
from mrpp_bench.baselines.prioritized import prioritized_plan
from mrpp_bench.baselines.search import astar

_OFFSETS = {(-1, 0): 0, (1, 0): 1, (0, -1): 2, (0, 1): 3}
_TURN_LEFT = (2, 3, 1, 0)
_TURN_RIGHT = (3, 2, 0, 1)
_EMPTY = NO_CELLS


def move_to_action(
    cell: tuple[int, int], target: tuple[int, int], heading: int, action_set: str
) -> int:
    """The env action that moves from ``cell`` to the neighbouring ``target`` (or waits).

    ``heading`` is the info code (0 up, 1 down, 2 left, 3 right); it matters for relative
    actions only.
    """
    if target == cell:
        return 0 if action_set == "absolute" else 4
    direction = _OFFSETS[(target[0] - cell[0], target[1] - cell[1])]
    if action_set == "absolute":
        return direction + 1
    h = int(heading)
    if direction == h:
        return 0
    if direction == _TURN_LEFT[h]:
        return 1
    if direction == _TURN_RIGHT[h]:
        return 2
    return 3


class _PlannerBase(Policy):
    name = "planner"

    def _begin(self, env: Any, infos: dict[str, dict]) -> np.ndarray:
        Policy.reset(self, env, {}, infos)
        self._env = env
        self._action_set = env.unwrapped.config.action_set
        # Cells searched by plans made outside act (at reset or on a replan) and not yet
        # reported in ``searched``.
        self._pending: dict[str, np.ndarray] = {}
        return env.state()

    def _report(self, agent: str, *searched_now: np.ndarray) -> None:
        """Set ``searched[agent]`` for this step: pending cells plus what this act searched."""
        parts = [self._pending.pop(agent, _EMPTY), *searched_now]
        self.searched[agent] = parts[0] if len(parts) == 1 else np.concatenate(parts)

    def _action(self, info: dict, target: tuple[int, int]) -> int:
        return move_to_action(info["cell"], target, info["heading"], self._action_set)


def coordinate(
    cells: dict[str, tuple[int, int]],
    wanted: dict[str, tuple[int, int]],
    state: np.ndarray,
) -> dict[str, tuple[int, int]]:
    """Turn each robot's wanted next cell into a safe one, deciding in agent order.

    A robot waits instead if its cell is held by a moving obstacle, already taken by an earlier
    robot's move, a swap with an earlier robot, or held by a robot that is not known to leave
    (an earlier robot that moves away may be followed). This keeps independent single-robot
    planners from meeting head-on in the same free cell forever.
    """
    holder = {cell: agent for agent, cell in cells.items()}
    moving = state[1] > 0
    final: dict[str, tuple[int, int]] = {}
    taken: set[tuple[int, int]] = set()
    for agent, target in wanted.items():
        cell = cells[agent]
        if target != cell:
            other = holder.get(target)
            blocked = (
                moving[target]
                or target in taken
                or (other is not None and (other not in final or final[other] == target))
                or (other is not None and final.get(other) == cell)
            )
            if blocked:
                target = cell
        final[agent] = target
        taken.add(target)
    return final


class AStarPolicy(_PlannerBase):
    """Each robot plans once with A* on the static map and follows its path, waiting while the
    next cell is held by a moving obstacle or another robot."""

    name = "astar"

    def __init__(self, connectivity: int = 4) -> None:
        super().__init__()
        self.connectivity = connectivity

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        state = self._begin(env, infos)
        self._static = state[0] > 0
        self._paths: dict[str, list[tuple[int, int]]] = {}
        for agent, info in infos.items():
            self._plan(agent, info)

    def _plan(self, agent: str, info: dict) -> None:
        result = astar(self._static, info["cell"], info["goal"], self.connectivity)
        self._paths[agent] = [tuple(p) for p in result.path.tolist()]
        self._pending[agent] = result.expanded
        self.stats[agent].expansions += result.expansions

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        agents = self._env.agents
        wanted = {}
        for agent in agents:
            info = infos[agent]
            path = self._paths[agent]
            cell = info["cell"]
            if path and cell not in path:  # pushed off its path: plan again from here
                self.stats[agent].replans += 1
                self._plan(agent, info)
                path = self._paths[agent]
            self._report(agent)
            wanted[agent] = path[min(path.index(cell) + 1, len(path) - 1)] if path else cell
        # The world blocks a robot (obstacle or robot in the way): it waits.
        cells = {agent: infos[agent]["cell"] for agent in agents}
        targets = coordinate(cells, wanted, self._env.state())
        return {agent: self._action(infos[agent], targets[agent]) for agent in agents}


class DStarLitePolicy(_PlannerBase):
    """Each robot keeps a map of what it sees (static obstacles, moving obstacles, other
    robots) and repairs its D* Lite search whenever that map changes."""

    name = "dstar_lite"

    def __init__(self, connectivity: int = 4) -> None:
        super().__init__()
        self.connectivity = connectivity

    @staticmethod
    def _occupied(state: np.ndarray) -> np.ndarray:
        """Static obstacles, moving obstacles and robots: what every robot sees this step."""
        return (state[0] > 0) | (state[1] > 0) | (state[2] > 0)

    @staticmethod
    def _seen(occupied: np.ndarray, cell: tuple[int, int]) -> np.ndarray:
        seen = occupied.copy()
        seen[cell] = False  # a robot is not an obstacle to itself
        return seen

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        state = self._begin(env, infos)
        self._planners: dict[str, DStarLite] = {}
        self._known: dict[str, np.ndarray] = {}
        self._paths: dict[str, list[tuple[int, int]]] = {}
        occupied = self._occupied(state)
        for agent, info in infos.items():
            known = self._seen(occupied, info["cell"])
            planner = DStarLite(known, info["cell"], info["goal"], self.connectivity)
            planner.plan()
            self._planners[agent] = planner
            self._known[agent] = known
            self._paths[agent] = [tuple(p) for p in planner.path().tolist()]
            self._pending[agent] = planner.last_searched
            self.stats[agent].expansions = planner.expansions

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        state = self._env.state()
        occupied = self._occupied(state)
        wanted: dict[str, tuple[int, int]] = {}
        for agent in self._env.agents:
            info = infos[agent]
            cell = info["cell"]
            planner = self._planners[agent]
            planner.move_to(cell)
            seen = self._seen(occupied, cell)
            changed = np.argwhere(seen != self._known[agent])
            searched_now = _EMPTY
            if len(changed):
                self._known[agent] = seen
                planner.update_cells([((r, c), bool(seen[r, c])) for r, c in changed.tolist()])
                before = planner.expansions
                planner.plan()
                stats = self.stats[agent]
                stats.replans += 1
                stats.expansions += planner.expansions - before
                searched_now = planner.last_searched
                path = [tuple(p) for p in planner.path().tolist()]
                old = self._paths[agent]
                remainder = old[old.index(cell) :] if cell in old else []
                if path and path != remainder:
                    stats.bypasses += 1
                self._paths[agent] = path
            elif cell not in self._paths[agent]:
                self._paths[agent] = [tuple(p) for p in planner.path().tolist()]
            self._report(agent, searched_now)
            path = self._paths[agent]
            wanted[agent] = cell
            if cell in path and path.index(cell) + 1 < len(path):
                wanted[agent] = path[path.index(cell) + 1]
        cells = {agent: infos[agent]["cell"] for agent in wanted}
        targets = coordinate(cells, wanted, state)
        return {agent: self._action(infos[agent], targets[agent]) for agent in wanted}


class PrioritizedPolicy(_PlannerBase):
    """Executes a prioritized-planning joint plan (space-time A*, reservation table); when the
    world knocks a robot off its schedule (a moving obstacle), every live robot replans from where
    it is."""

    name = "prioritized"

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        state = self._begin(env, infos)
        self._static = state[0] > 0
        config = env.unwrapped.config
        self._remove = config.on_goal == "remove"
        self._horizon = config.max_steps
        self._plan(infos, list(infos), state)

    #: Steps for which a replan keeps clear of the cells around moving obstacles seen now.
    AVOID_STEPS = 2

    def _plan(self, infos: dict[str, dict], agents: list[str], state: np.ndarray) -> None:
        starts = np.array([infos[a]["cell"] for a in agents], dtype=np.int64)
        goals = np.array([infos[a]["goal"] for a in agents], dtype=np.int64)
        robots = {tuple(cell) for cell in starts.tolist()}
        height, width = self._static.shape
        avoid = {}
        for r, c in np.argwhere(state[1] > 0).tolist():
            for dr, dc in ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)):
                cell = (r + dr, c + dc)
                if 0 <= cell[0] < height and 0 <= cell[1] < width and cell not in robots:
                    avoid[cell] = self.AVOID_STEPS
        result = prioritized_plan(
            self._static,
            starts,
            goals,
            remove_on_goal=self._remove,
            horizon=self._horizon,
            transient=avoid,
        )
        self._t = 0
        self._paths = {}
        for agent, plan in zip(agents, result.plans, strict=True):
            self._paths[agent] = [tuple(p) for p in plan.path.tolist()]
            self._pending[agent] = plan.expanded
            self.stats[agent].expansions += plan.expansions

    def _scheduled(self, agent: str, t: int, cell: tuple[int, int]) -> tuple[int, int]:
        path = self._paths[agent]
        return path[min(t, len(path) - 1)] if path else cell

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        agents = list(self._env.agents)
        off_schedule = any(
            self._scheduled(a, self._t, infos[a]["cell"]) != infos[a]["cell"] for a in agents
        )
        state = self._env.state()
        if off_schedule:
            for agent in agents:
                self.stats[agent].replans += 1
            self._plan(infos, agents, state)
        moving = state[1] > 0
        actions = {}
        for agent in agents:
            cell = infos[agent]["cell"]
            self._report(agent)
            target = self._scheduled(agent, self._t + 1, cell)
            if moving[target]:
                target = cell  # a moving obstacle is in the way: wait, and replan next step
            actions[agent] = self._action(infos[agent], target)
        self._t += 1
        return actions


class RandomPolicy(_PlannerBase):
    """Uniform random actions from a generator seeded at ``reset``."""

    name = "random"

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        self._begin(env, infos)
        self._rng = np.random.default_rng(seed)

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        agents = self._env.agents
        draws = self._rng.integers(0, 5, size=len(agents)).tolist()
        return dict(zip(agents, draws, strict=True))


POLICIES: dict[str, type] = {
    "astar": AStarPolicy,
    "dstar_lite": DStarLitePolicy,
    "prioritized": PrioritizedPolicy,
    "random": RandomPolicy,
}


def make_policy(name: str, **kwargs: Any) -> Policy:
    """A planner policy by name: ``astar``, ``dstar_lite``, ``prioritized`` or ``random``."""
    if name not in POLICIES:
        raise ValueError(f"unknown method {name!r}; choose one of {sorted(POLICIES)}")
    return POLICIES[name](**kwargs)
