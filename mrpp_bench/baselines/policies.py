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

import numba
import numpy as np

from mrpp_bench.baselines.base import NO_CELLS, Policy, move_to_action
from mrpp_bench.baselines.classical import OnlinePIBT, moving_obstacle_flags
from mrpp_bench.baselines.dstar_lite import DStarLite
from mrpp_bench.baselines.mapf import MAPF_POLICIES
from mrpp_bench.baselines.prioritized import Reservations, prioritized_plan, space_time_astar
from mrpp_bench.baselines.search import astar
from mrpp_bench.baselines.teacher import CostToGoPolicy, PIBTStatePolicy
from mrpp_bench.core.search import bfs_distances

_EMPTY = NO_CELLS


class _PlannerBase(Policy):
    name = "planner"
    reads_observations = False  # they read the env's state() and the infos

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
    state: np.ndarray | None = None,
    moving: np.ndarray | None = None,
) -> tuple[dict[str, tuple[int, int]], dict[str, str | None]]:
    """Turn each robot's wanted next cell into a safe one, deciding in agent order.

    A robot waits instead if its cell is held by a moving obstacle, already taken by an earlier
    robot's move, a swap with an earlier robot, or held by a robot that is not known to leave
    (an earlier robot that moves away may be followed). This keeps independent single-robot
    planners from meeting head-on in the same free cell forever.

    Args:
        cells: Each robot's cell.
        wanted: Each robot's wanted next cell, in the order robots decide.
        state: The env's ``state()`` (its moving obstacles' channel is read), or
        moving: ``bool (H, W)``, True where a moving obstacle is (the world's ``moving_grid``).

    Returns:
        ``(targets, blockers)``: the cell each robot goes to, and for each robot made to wait
        the robot that held or claimed its wanted cell (``None`` for a moving obstacle or when it
        did not have to wait).
    """
    holder = {cell: agent for agent, cell in cells.items()}
    if moving is None:
        moving = state[1] > 0
    final: dict[str, tuple[int, int]] = {}
    claimed: dict[tuple[int, int], str] = {}
    blockers: dict[str, str | None] = {}
    for agent, target in wanted.items():
        cell = cells[agent]
        blocker = None
        if target != cell:
            other = holder.get(target)
            if moving[target]:
                target = cell
            elif target in claimed:
                blocker, target = claimed[target], cell
            elif other is not None and (
                other not in final or final[other] == target or final[other] == cell
            ):
                # Not known to leave, stays, or would swap with this robot.
                blocker, target = other, cell
        final[agent] = target
        blockers[agent] = blocker
        claimed[target] = agent
    return final, blockers


def _occupied_or_threatened(cell: tuple[int, int], state: np.ndarray) -> bool:
    """The cell holds a robot or moving obstacle, or a moving obstacle may step into it."""
    r, c = cell
    if state[1, r, c] > 0 or state[2, r, c] > 0:
        return True
    height, width = state.shape[1:]
    return any(
        0 <= r + dr < height and 0 <= c + dc < width and state[1, r + dr, c + dc] > 0
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
    )


@numba.njit(cache=True, nogil=True)
def _avoid_kernel(state, row, col, goal_row, goal_col, radius):
    """``_SingleRobotPlanner._avoid_cells``: in the box of ``radius`` around the cell, the
    cells within Manhattan ``radius`` that hold a robot or a moving obstacle, and the box cells
    next to those moving obstacles; never a wall, the robot's cell or its goal."""
    height, width = state.shape[1], state.shape[2]
    r0, r1 = max(row - radius, 0), min(row + radius + 1, height)
    c0, c1 = max(col - radius, 0), min(col + radius + 1, width)
    avoid = np.zeros((r1 - r0, c1 - c0), dtype=np.bool_)
    for r in range(r0, r1):
        for c in range(c0, c1):
            if abs(r - row) + abs(c - col) > radius:
                continue
            if state[2, r, c] > 0:
                avoid[r - r0, c - c0] = True
            if state[1, r, c] > 0:
                avoid[r - r0, c - c0] = True
                # Where the moving obstacle may step next (inside the box).
                for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    rr, cc = r + dr, c + dc
                    if r0 <= rr < r1 and c0 <= cc < c1:
                        avoid[rr - r0, cc - c0] = True
    out = np.empty((avoid.size, 2), dtype=np.int64)
    count = 0
    for r in range(r0, r1):
        for c in range(c0, c1):
            if not avoid[r - r0, c - c0] or state[0, r, c] > 0:
                continue
            if (r == row and c == col) or (r == goal_row and c == goal_col):
                continue
            out[count, 0], out[count, 1] = r, c
            count += 1
    return out[:count].copy()


class _SingleRobotPlanner(_PlannerBase):
    """Robots plan alone and take turns through ``coordinate``; a robot that has made no
    progress for ``PATIENCE`` steps replans around what blocks it (deadlock and livelock
    recovery). No progress: the robot has not entered a cell new to it (since its last recovery)
    for that many steps, either waiting with its next cell held or threatened, or shuttling
    between cells it has been in.

    Recovery plan: the cells within Manhattan distance ``AVOID_RADIUS`` of the robot that hold
    another robot or a moving obstacle, and the free neighbours of those moving obstacles (where
    they may go next), are treated as blocked for that plan; the robot's own goal never is. When
    two robots wait on each other, only the one with the larger index replans at first (the other
    keeps its path and passes once the way is clear), so two robots never swerve into the same
    detour; if its plan finds no way round, the other replans next. A robot whose recovery finds
    no way round steps aside for one step, to a free neighbour that nothing holds or threatens
    (a moving obstacle trapped between robots and a wall, on the shared goal say, can then get
    out), and plans again from there. A recovery counts as a replan (and as a bypass when the
    path changed).
    """

    #: Steps without moving after which a robot replans around what blocks it.
    PATIENCE = 3
    #: Radius (Manhattan) around the robot within which robots and moving obstacles are avoided.
    AVOID_RADIUS = 3

    def _begin_single(self, env: Any, infos: dict[str, dict]) -> np.ndarray:
        state = self._begin(env, infos)
        self._static = state[0] > 0
        self._index = {agent: i for i, agent in enumerate(infos)}
        self._paths: dict[str, list[tuple[int, int]]] = {}
        self._previous: dict[str, tuple[int, int]] = {a: infos[a]["cell"] for a in infos}
        self._still = dict.fromkeys(infos, 0)  # steps since the robot last entered a new cell
        self._visited: dict[str, set[tuple[int, int]]] = {a: {infos[a]["cell"]} for a in infos}
        self._moved = dict.fromkeys(infos, False)
        self._blockers: dict[str, str | None] = dict.fromkeys(infos)
        self._failed = dict.fromkeys(infos, False)  # last recovery found no way round
        return state

    def _next_cell(self, agent: str, cell: tuple[int, int]) -> tuple[int, int]:
        path = self._paths[agent]
        if cell in path:
            k = path.index(cell)
            if k + 1 < len(path):
                return path[k + 1]
        return cell

    def _update_still(self, agents: list[str], infos: dict[str, dict]) -> None:
        """Count the steps since each robot last entered a cell new to it: waiting and
        shuttling between cells it has been in both count as no progress."""
        for agent in agents:
            cell = infos[agent]["cell"]
            self._moved[agent] = cell != self._previous[agent]
            if cell in self._visited[agent]:
                self._still[agent] += 1
            else:
                self._visited[agent].add(cell)
                self._still[agent] = 0
                self._failed[agent] = False
            self._previous[agent] = cell

    def _should_recover(self, agent: str, cell: tuple[int, int], state: np.ndarray) -> bool:
        if self._still[agent] < self.PATIENCE:
            return False
        ahead = self._next_cell(agent, cell)
        if not self._moved[agent] and ahead != cell and not _occupied_or_threatened(ahead, state):
            return False  # it waited, but the way is clear now: go on
        other = self._blockers.get(agent)
        return not (
            other is not None
            and self._still.get(other, 0) >= self.PATIENCE
            and self._blockers.get(other) == agent
            and self._index[other] > self._index[agent]
            and not self._failed[other]
        )

    def _recovered(self, agent: str, cell: tuple[int, int]) -> None:
        # Cells on the way out count as progress again.
        self._still[agent] = 0
        self._visited[agent] = {cell}

    def _avoid_cells(self, cell: tuple[int, int], goal: tuple[int, int], state: np.ndarray):
        """Cells a recovery plan treats as blocked (see the class docstring), in row-major
        order."""
        return _avoid_kernel(state, cell[0], cell[1], goal[0], goal[1], self.AVOID_RADIUS)

    def _give_way(
        self, cell: tuple[int, int], state: np.ndarray, obstacles: np.ndarray | None = None
    ) -> tuple[int, int]:
        """A free neighbour no robot or moving obstacle holds or threatens, farthest from the
        nearest moving obstacle (first in up, down, left, right order on ties); else ``cell``.
        ``obstacles``: the moving obstacles' cells, ``np.argwhere(state[1] > 0)`` if not given
        (an ``act`` finds them once for all its robots)."""
        height, width = state.shape[1:]
        if obstacles is None:
            obstacles = np.argwhere(state[1] > 0)
        best, best_gap = cell, -1
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            r, c = cell[0] + dr, cell[1] + dc
            if not (0 <= r < height and 0 <= c < width) or state[0, r, c] > 0:
                continue
            if _occupied_or_threatened((r, c), state):
                continue
            gap = int(np.abs(obstacles - (r, c)).sum(axis=1).min()) if len(obstacles) else 0
            if gap > best_gap:
                best, best_gap = (r, c), gap
        return best

    def _set_path(self, agent: str, cell: tuple[int, int], path: list[tuple[int, int]]) -> None:
        """Adopt a new path, counting a bypass when it differs from the rest of the old one."""
        old = self._paths.get(agent)
        if old is not None:  # not the first plan
            remainder = old[old.index(cell) :] if cell in old else []
            if path and path != remainder:
                self.stats[agent].bypasses += 1
        self._paths[agent] = path

    def _coordinate(self, agents: list[str], infos: dict[str, dict], wanted, state, moving=None):
        cells = {agent: infos[agent]["cell"] for agent in agents}
        targets, self._blockers = coordinate(cells, wanted, state, moving)
        return {agent: self._action(infos[agent], targets[agent]) for agent in agents}


def _four_connected(connectivity: int) -> int:
    if connectivity != 4:
        raise ValueError(
            f"connectivity={connectivity!r}: the world moves robots in 4 directions, so its "
            "planners plan 4-connected; use connectivity=4 (mrpp_bench.baselines.search.astar "
            "plans 8-connected paths on a map)"
        )
    return connectivity


class AStarPolicy(_SingleRobotPlanner):
    """Each robot plans once with A* on the static map and follows its path, waiting while the
    next cell is held by a moving obstacle or another robot. A robot pushed off its path plans
    again on the static map; one that has made no progress for ``PATIENCE`` steps plans around what
    blocks it (see ``_SingleRobotPlanner``).

    Args:
        connectivity: 4, the world's moves.
    """

    name = "astar"

    def __init__(self, connectivity: int = 4) -> None:
        super().__init__()
        self.connectivity = _four_connected(connectivity)

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        self._begin_single(env, infos)
        for agent, info in infos.items():
            self._plan(agent, info["cell"], info["goal"], self._static)

    def _plan(
        self, agent: str, cell: tuple[int, int], goal: tuple[int, int], grid: np.ndarray
    ) -> bool:
        result = astar(grid, cell, goal, self.connectivity)
        self._pending[agent] = np.concatenate([self._pending.get(agent, _EMPTY), result.expanded])
        self.stats[agent].expansions += result.expansions
        if not result.found:
            return False
        self._set_path(agent, cell, [tuple(p) for p in result.path.tolist()])
        return True

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        agents = list(self._env.agents)
        moving_grid = self._env.unwrapped.world.moving_grid
        # The global state image only when a robot needs it (a recovery, a step aside): most
        # steps follow paths and coordinate on the moving obstacles' grid alone.
        state = moving_cells = None
        self._update_still(agents, infos)
        wanted = {}
        for agent in agents:
            info = infos[agent]
            cell, goal = info["cell"], info["goal"]
            path = self._paths.get(agent, [])
            if path and path[-1] != goal:  # a new goal (on_goal="next"): plan to it
                self.stats[agent].replans += 1
                self._recovered(agent, cell)  # progress counts afresh on the way to it
                self._failed[agent] = not self._plan(agent, cell, goal, self._static)
            elif path and cell not in path:  # pushed off its path: plan again from here
                self.stats[agent].replans += 1
                self._plan(agent, cell, goal, self._static)
            elif self._still[agent] >= self.PATIENCE and self._should_recover(
                agent, cell, state := self._env.state() if state is None else state
            ):
                self.stats[agent].replans += 1
                avoid = self._avoid_cells(cell, goal, state)
                grid = self._static.copy()
                grid[avoid[:, 0], avoid[:, 1]] = True
                self._failed[agent] = not self._plan(agent, cell, goal, grid)
                self._recovered(agent, cell)
            self._report(agent)
            if self._failed[agent]:
                state = self._env.state() if state is None else state
                if moving_cells is None:
                    moving_cells = np.argwhere(moving_grid)
                wanted[agent] = self._give_way(cell, state, moving_cells)
            else:
                wanted[agent] = self._next_cell(agent, cell)
        return self._coordinate(agents, infos, wanted, state, moving_grid)


class DStarLitePolicy(_SingleRobotPlanner):
    """Each robot keeps a D* Lite search over the map it senses (static and moving obstacles):
    every change goes into the search at once, and the robot searches again (a replan) when a
    cell of its path within ``LOOKAHEAD`` cells ahead becomes blocked, when it is off its path,
    or in a recovery. Other robots are handled like ``astar``'s: wait
    in turn, and a robot that has made no progress for ``PATIENCE`` steps adds the robots and moving
    obstacles around it to its map for ``HOLD`` steps (a recovery replan).

    Args:
        connectivity: 4, the world's moves (8-connected plans have diagonal steps no action
            makes: use ``mrpp_bench.baselines.search.astar`` for those).
        sense_robots: Also treat every other robot as an obstacle in the map (the behaviour of
            mrpp-bench 0.1). Robots then replan whenever any robot moves, and two robots that
            meet head-on can swerve into each other's detour for ever; off by default.
    """

    name = "dstar_lite"

    #: Steps a recovery keeps the cells it avoids blocked in the robot's map.
    HOLD = 8

    def __init__(self, connectivity: int = 4, sense_robots: bool = False) -> None:
        super().__init__()
        self.connectivity = _four_connected(connectivity)
        self.sense_robots = sense_robots

    #: Cells of its path ahead a robot checks: it searches again only when one of them is
    #: blocked in its map (or it is off its path, or recovering), so obstacles moving far away
    #: do not make it switch back and forth between routes.
    LOOKAHEAD = 3

    def _blocked_ahead(
        self, path: list[tuple[int, int]], cell: tuple[int, int], grid: np.ndarray
    ) -> bool:
        k = path.index(cell)
        return any(grid[c] for c in path[k + 1 : k + 1 + self.LOOKAHEAD])

    def _sensed(self, state: np.ndarray) -> np.ndarray:
        """What every robot senses this step: static and moving obstacles (and robots)."""
        sensed = (state[0] > 0) | (state[1] > 0)
        if self.sense_robots:
            sensed |= state[2] > 0
        return sensed

    def _map_of(self, agent: str, sensed: np.ndarray, cell: tuple[int, int], goal) -> np.ndarray:
        grid = sensed.copy()
        holds = self._holds[agent]
        if holds:
            cells = np.array(list(holds), dtype=np.int64)
            grid[cells[:, 0], cells[:, 1]] = True
        grid[cell] = False  # a robot is not an obstacle to itself
        if self.sense_robots:
            grid[goal] = grid[goal] and self._static[goal]  # a robot on the goal will leave
        return grid

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        state = self._begin_single(env, infos)
        self._planners: dict[str, DStarLite] = {}
        self._holds: dict[str, dict[tuple[int, int], int]] = {agent: {} for agent in infos}
        self._t = 0
        sensed = self._sensed(state)
        for agent, info in infos.items():
            cell, goal = info["cell"], info["goal"]
            planner = DStarLite(
                self._map_of(agent, sensed, cell, goal), cell, goal, self.connectivity
            )
            planner.plan()
            self._planners[agent] = planner
            self._paths[agent] = [tuple(p) for p in planner.path().tolist()]
            self._pending[agent] = planner.last_searched
            self.stats[agent].expansions = planner.expansions

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        agents = list(self._env.agents)
        moving_grid = self._env.unwrapped.world.moving_grid
        # The global state image only when a robot needs it (sensing robots, a recovery, a step
        # aside): most steps sense the static map and the moving obstacles' grid alone.
        state = self._env.state() if self.sense_robots else None
        sensed = self._sensed(state) if self.sense_robots else self._static | moving_grid
        moving_cells = None
        self._update_still(agents, infos)
        self._t += 1
        wanted: dict[str, tuple[int, int]] = {}
        for agent in agents:
            info = infos[agent]
            cell, goal = info["cell"], info["goal"]
            planner = self._planners[agent]
            holds = self._holds[agent]
            for held in [c for c, until in holds.items() if until < self._t]:
                del holds[held]
            stats = self.stats[agent]
            if planner.goal != goal[0] * planner.width + goal[1]:
                # A new goal (on_goal="next"): D* Lite's search is rooted at the goal, so a new
                # search on the map as the robot senses it now.
                stats.replans += 1
                self._recovered(agent, cell)
                planner = DStarLite(
                    self._map_of(agent, sensed, cell, goal), cell, goal, self.connectivity
                )
                planner.plan()
                self._planners[agent] = planner
                stats.expansions += planner.expansions
                self._pending[agent] = planner.last_searched
                self._paths[agent] = [tuple(p) for p in planner.path().tolist()]
                self._failed[agent] = not self._paths[agent]
            recover = self._still[agent] >= self.PATIENCE and self._should_recover(
                agent, cell, state := self._env.state() if state is None else state
            )
            if recover:
                stats.replans += 1
                self._recovered(agent, cell)
                for r, c in self._avoid_cells(cell, goal, state).tolist():
                    holds[(r, c)] = self._t + self.HOLD
            planner.move_to(cell)
            grid = self._map_of(agent, sensed, cell, goal)
            changed = planner.sync(grid)  # D* Lite takes every change; it searches on demand
            path = self._paths[agent]
            searched_now = _EMPTY
            if recover or cell not in path or (changed and self._blocked_ahead(path, cell, grid)):
                before = planner.expansions
                planner.plan()
                if not recover:
                    stats.replans += 1
                stats.expansions += planner.expansions - before
                searched_now = planner.last_searched
                path = [tuple(p) for p in planner.path().tolist()]
                if recover:
                    self._failed[agent] = not path
                self._set_path(agent, cell, path)
            self._report(agent, searched_now)
            if self._failed[agent]:
                state = self._env.state() if state is None else state
                if moving_cells is None:
                    moving_cells = np.argwhere(moving_grid)
                wanted[agent] = self._give_way(cell, state, moving_cells)
            else:
                wanted[agent] = self._next_cell(agent, cell)
        return self._coordinate(agents, infos, wanted, state, moving_grid)


class PrioritizedPolicy(_PlannerBase):
    """Executes a prioritized-planning joint plan (space-time A*, reservation table); when the
    world knocks a robot off its schedule (a moving obstacle), every live robot replans from where
    it is. A robot given a new goal (``on_goal="next"``) plans alone, in index order, around
    the rest of the others' schedules.

    Args:
        heuristic: ``"manhattan"`` (default: no table, searched cells = space-time expansions)
            or ``"distance"`` (BFS distance tables; their cells count as searched).
        max_expansions: Space-time expansions per robot and plan before that robot is given
            up (it waits where it is, and the others plan around it).
    """

    name = "prioritized"
    #: Steps whose conflicts a plan resolves (None: the whole episode).
    window: int | None = None
    #: Steps between full replans (None: only when a robot is off its schedule).
    period: int | None = None

    def __init__(self, heuristic: str = "manhattan", max_expansions: int = 200_000) -> None:
        super().__init__()
        if heuristic not in ("manhattan", "distance"):
            raise ValueError(f"heuristic must be 'manhattan' or 'distance', got {heuristic!r}")
        if not isinstance(max_expansions, int) or max_expansions < 1:
            raise ValueError(f"max_expansions must be a positive integer, got {max_expansions!r}")
        self.heuristic = heuristic
        self.max_expansions = max_expansions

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
        # Robots that stay on their goals hold them for good; lifelong ones move on. Under
        # classical MAPF ("nothing") a robot may leave its goal, but a plan that keeps it
        # there once arrived is a valid classical plan (prioritized planning's usual rule).
        self._stays = config.on_goal in ("stay", "nothing")
        self._lifelong = config.on_goal == "next"
        self._horizon = config.max_steps
        self._goal_of = {agent: infos[agent]["goal"] for agent in infos}
        # Lifelong: PIBT executes the plan (every robot's next cell checked against the others'
        # actual next cells and the moving obstacles), so no robot runs into one whose plan
        # failed or that an obstacle stopped.
        self._executor = None
        self._index = {agent: i for i, agent in enumerate(env.possible_agents)}
        if self._lifelong:
            world = env.unwrapped.world
            self._executor = OnlinePIBT(self._static, world.goals, world.positions, seed=seed)
        self._plan(infos, list(infos), state)

    #: Steps for which a replan keeps clear of the cells around moving obstacles seen now.
    AVOID_STEPS = 2

    def _avoid(self, state: np.ndarray, robots: set[tuple[int, int]]) -> dict:
        """Cells around moving obstacles seen now, kept clear for ``AVOID_STEPS``."""
        height, width = self._static.shape
        avoid = {}
        for r, c in np.argwhere(state[1] > 0).tolist():
            for dr, dc in ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)):
                cell = (r + dr, c + dc)
                if 0 <= cell[0] < height and 0 <= cell[1] < width and cell not in robots:
                    avoid[cell] = self.AVOID_STEPS
        return avoid

    def _plan(self, infos: dict[str, dict], agents: list[str], state: np.ndarray) -> None:
        starts = np.array([infos[a]["cell"] for a in agents], dtype=np.int64)
        goals = np.array([infos[a]["goal"] for a in agents], dtype=np.int64)
        avoid = self._avoid(state, {tuple(cell) for cell in starts.tolist()})
        obstacles = self._static
        if self._stays:
            # Robots that finished stay on their goals for good: walls for this plan.
            finished = [a for a in infos if a not in set(agents)]
            if finished:
                obstacles = self._static.copy()
                for agent in finished:
                    obstacles[tuple(infos[agent]["cell"])] = True
        result = prioritized_plan(
            obstacles,
            starts,
            goals,
            remove_on_goal=not self._stays,
            horizon=self._horizon,
            transient=avoid,
            heuristic=self.heuristic,
            max_expansions=self.max_expansions,
            window=self.window,
        )
        self._t = 0
        self._paths = {}
        for agent, plan in zip(agents, result.plans, strict=True):
            self._paths[agent] = [tuple(p) for p in plan.path.tolist()]
            self._pending[agent] = plan.expanded
            self.stats[agent].expansions += plan.expansions

    def _replan_alone(
        self, movers: list[str], infos: dict[str, dict], state: np.ndarray
    ) -> list[str]:
        """Plan ``movers`` one by one (in this order) around the others' schedules from now;
        returns those that found no plan (they wait where they are; the others' schedules may
        run through their cells unless a full plan held them there)."""
        t0 = self._t
        failed = []
        reservations = Reservations(self._static.shape)
        moving_now = set(movers)
        for agent in self._env.agents:
            if agent in moving_now:
                continue
            cell = infos[agent]["cell"]
            rest = self._paths[agent][t0:] or [cell]
            reservations.add_path(rest, stays_at_goal=False)
            # After its schedule a robot waits where it ends (one that arrives with
            # on_goal="remove" leaves).
            if not (self._remove and rest[-1] == infos[agent]["goal"]):
                end, (r, c) = len(rest) - 1, rest[-1]
                reservations.forever[r, c] = min(reservations.forever[r, c], end)
        for agent in movers:
            reservations.hold(0, infos[agent]["cell"])
        reservations.add_transient(self._avoid(state, set()))
        for agent in movers:
            cell, goal = tuple(infos[agent]["cell"]), tuple(infos[agent]["goal"])
            reservations.release(0, cell)
            distance = bfs_distances(self._static, goal) if self.heuristic == "distance" else None
            plan = space_time_astar(
                self._static,
                cell,
                goal,
                reservations,
                stays_at_goal=self._stays,
                horizon=max(self._horizon - self._env.unwrapped.world.t, 1),
                max_expansions=self.max_expansions,
                distance=distance,
                heuristic=self.heuristic,
                window=self.window,
            )
            path = [tuple(p) for p in plan.path.tolist()]
            if path:
                reservations.add_path(path, self._stays and path[-1] == goal)
            else:
                failed.append(agent)
                reservations.forever[cell] = 0  # it waits here: the movers after it know
            # Schedules are indexed by the time since the last full plan.
            self._paths[agent] = [cell] * t0 + path if path else []
            expanded = plan.expanded.reshape(-1, 2)
            if distance is not None:
                expanded = np.concatenate([expanded, np.argwhere(distance >= 0)])
            self._pending[agent] = np.concatenate([self._pending.get(agent, _EMPTY), expanded])
            self.stats[agent].expansions += plan.expansions
        return failed

    def _scheduled(self, agent: str, t: int, cell: tuple[int, int]) -> tuple[int, int]:
        path = self._paths[agent]
        return path[min(t, len(path) - 1)] if path else cell

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        agents = list(self._env.agents)
        off_schedule = any(
            self._scheduled(a, self._t, infos[a]["cell"]) != infos[a]["cell"] for a in agents
        )
        new_goal = [a for a in agents if infos[a]["goal"] != self._goal_of[a]]
        for agent in new_goal:
            self._goal_of[agent] = infos[agent]["goal"]
        retry = []
        if self._lifelong:
            # A lifelong robot whose last plan failed is held where it is (the others' plans
            # go around it); it tries again each step, as the traffic moves on.
            retry = [a for a in agents if not self._paths[a] and a not in new_goal]
        due = self.period is not None and self._t >= self.period
        state = self._env.state()
        if self._executor is not None and off_schedule and not due:
            # The executor kept every robot safe; the ones it moved off their schedules plan
            # again alone, around the others (a full plan waits for the period).
            retry += [
                a
                for a in agents
                if self._scheduled(a, self._t, infos[a]["cell"]) != infos[a]["cell"]
                and a not in new_goal
                and a not in retry
            ]
            off_schedule = False
        if off_schedule or due:
            for agent in agents:
                self.stats[agent].replans += 1
            self._plan(infos, agents, state)
        elif new_goal or retry:
            for agent in new_goal:
                self.stats[agent].replans += 1
            failed = self._replan_alone(new_goal + retry, infos, state)
            if set(failed) & set(new_goal):
                # A robot found no way around the others' schedules: it would wait where they
                # pass. Everyone plans again, the robots without a plan held where they are.
                for agent in agents:
                    self.stats[agent].replans += 1
                self._plan(infos, agents, state)
        moving = state[1] > 0
        if self._executor is not None:
            return self._execute(agents, infos)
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

    def _execute(self, agents: list[str], infos: dict[str, dict]) -> dict[str, int]:
        """The schedules' next cells through PIBT (``OnlinePIBT`` with them as each robot's
        first choice): collision free whatever the schedules say."""
        world = self._env.unwrapped.world
        names = self._env.possible_agents
        want = np.full((len(names), 2), -1, dtype=np.int64)
        for agent in agents:
            cell = infos[agent]["cell"]
            self._report(agent)
            want[self._index[agent]] = self._scheduled(agent, self._t + 1, cell)
        self._executor.set_goals(world.goals)
        blocked, risky = moving_obstacle_flags(world)
        nxt = self._executor.step(
            world.positions, frozen=~world.live, blocked=blocked, risky=risky, want=want
        )
        self._t += 1
        return {
            agent: self._action(infos[agent], tuple(nxt[self._index[agent]].tolist()))
            for agent in agents
        }


class WindowedPolicy(PrioritizedPolicy):
    """Windowed prioritized planning in the manner of RHCR (Li et al., AAAI 2021): every
    ``period`` steps all live robots plan again, resolving conflicts for the next ``window``
    steps only (beyond it a path is the heuristic's estimate), so each plan is short however
    long the episode. As ``prioritized``, a robot off its schedule makes everyone replan at once
    and a robot given a new goal plans alone around the others. RHCR plans each robot's known
    goal sequence; here a robot knows only its current goal (the env reveals the next on
    arrival).

    Args:
        window: ``w``, the steps whose conflicts a plan resolves (>= 1).
        period: ``h``, the steps between full replans (``1 <= h <= w``, so a schedule never
            runs out before the next plan).
        heuristic: As ``prioritized``'s (default ``"distance"``: windows end anywhere on the
            map, where Manhattan distance misleads in corridors).
        max_expansions: As ``prioritized``'s.
    """

    name = "windowed"

    def __init__(
        self,
        window: int = 20,
        period: int = 5,
        heuristic: str = "distance",
        max_expansions: int = 20_000,
    ) -> None:
        super().__init__(heuristic=heuristic, max_expansions=max_expansions)
        for option, value in (("window", window), ("period", period)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{option} must be a whole number >= 1, got {value!r}")
        if period > window:
            raise ValueError(
                f"period={period} is longer than window={window}: schedules would run out "
                "before the next plan; use period <= window"
            )
        self.window = window
        self.period = period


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
    "windowed": WindowedPolicy,
    "random": RandomPolicy,
    "cost_to_go": CostToGoPolicy,
    "pibt_state": PIBTStatePolicy,
    **MAPF_POLICIES,
}


def make_policy(name: str, **kwargs: Any) -> Policy:
    """A planner or solver policy by name: ``astar``, ``dstar_lite``, ``prioritized``,
    ``windowed``, ``random``, ``cost_to_go`` and ``pibt_state`` (the DQN's teachers), or a
    MAPF solver of ``mrpp_bench.baselines.mapf`` (``lacam``, ``pibt``, ``cbs``, ``lns``,
    ``pymapf_lacam``, ``pymapf_pibt``)."""
    if name not in POLICIES:
        raise ValueError(f"unknown method {name!r}; choose one of {sorted(POLICIES)}")
    return POLICIES[name](**kwargs)
