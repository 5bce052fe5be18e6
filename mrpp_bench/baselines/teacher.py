"""Memoryless experts, the teachers of the DQN's ``demo`` recipes: ``cost_to_go`` and
``pibt_state`` (``PIBTStateTeacher``: PIBT with priorities from the robots' cells, for maps
where robots meet head-on).

``cost_to_go``:

Each live robot, in index order, steps to the first neighbour (up, down, left, right) one step
closer to its goal on the static map (breadth-first cost-to-go) that is safe to enter, and waits
when none is:

- not a moving obstacle's cell nor a neighbour of one (where it may step next: ``docs/rules.md``
  blocks a move into either);
- not a cell an earlier robot (lower index) goes to or stays in;
- not a robot's cell, unless that robot is an earlier one that leaves it, and not towards the
  robot's own cell (a swap). A later robot has not decided yet, so its cell counts as held; a
  finished robot left on the grid (``on_goal="stay"``) holds its cell for good.

The action is a function of the state alone (no plan, no memory), which is what an expert asked
about the states a learner visits must be (DAgger, Ross et al. 2011): ``BatchedGridEnv(
expert="cost_to_go")`` labels every state it returns with it. Waiting is always safe under the
rules (a moving obstacle does not enter a robot's cell, a robot is not pushed), so the teacher never
collides; it can deadlock where two robots need to pass each other in a corridor (it has no
recovery, unlike ``astar``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numba
import numpy as np

from mrpp_bench.baselines.base import Policy
from mrpp_bench.baselines.pibt import NO_AVOID, neighbour_table, pibt_step
from mrpp_bench.core.world import STAY, direction_to_relative

_UNDECIDED = -2


@numba.njit(cache=True)
def _teacher_kernel(obstacles, moving, robot_grid, positions, live, dist, out):  # pragma: no cover
    worlds, n = live.shape
    height, width = obstacles.shape[1], obstacles.shape[2]
    claimed = np.full((height, width), -1, dtype=np.int64)
    decided = np.empty(n, dtype=np.int64)  # each robot's next cell (r * width + c)
    drs = (-1, 1, 0, 0)
    dcs = (0, 0, -1, 1)
    for w in range(worlds):
        decided[:] = _UNDECIDED
        for k in range(n):
            out[w, k] = STAY
            if not live[w, k]:
                continue
            r, c = positions[w, k, 0], positions[w, k, 1]
            here = dist[w, k, r, c]
            target = r * width + c
            if here > 0:
                for d in range(4):
                    rr, cc = r + drs[d], c + dcs[d]
                    if rr < 0 or rr >= height or cc < 0 or cc >= width:
                        continue
                    if obstacles[w, rr, cc] or dist[w, k, rr, cc] != here - 1:
                        continue
                    threatened = moving[w, rr, cc]
                    for e in range(4):
                        mr, mc = rr + drs[e], cc + dcs[e]
                        if 0 <= mr < height and 0 <= mc < width and moving[w, mr, mc]:
                            threatened = True
                    if threatened or claimed[rr, cc] >= 0:
                        continue
                    other = robot_grid[w, rr, cc]
                    if other >= 0 and other != k:
                        if not live[w, other] or decided[other] == _UNDECIDED:
                            continue  # finished and staying, or not known to leave
                        if decided[other] == rr * width + cc or decided[other] == target:
                            continue  # it stays, or it would swap with this robot
                    out[w, k] = d
                    target = rr * width + cc
                    break
            decided[k] = target
            claimed[target // width, target % width] = k
        for k in range(n):  # clear this world's claims for the next
            if decided[k] >= 0:
                claimed[decided[k] // width, decided[k] % width] = -1


class _GoalMaps:
    """Each robot's distance map to its goal, per slot of a stack of worlds, kept between
    calls: the maps come from each world's own cache (``World.distances_to``); a robot's map
    is refreshed when its goal changes or its slot holds another ``World`` (a new episode: a
    new map, even where the goals are the same). Subclasses store the maps their way."""

    def __init__(self) -> None:
        self._shape: tuple | None = None
        self._goal_of = np.empty((0, 0, 2), dtype=np.int64)  # the goal each map was made for
        self._worlds: list[Any] = []  # the World each slot's maps were made for

    def _allocate(self, obstacles: np.ndarray, n: int) -> None:
        """Room for ``n`` maps a slot (the stack's shape changed)."""

    def _new_world(self, w: int, obstacles: np.ndarray) -> None:
        """Slot ``w`` holds a new ``World`` with static map ``obstacles``."""

    def _store(self, w: int, k: int, distances: np.ndarray) -> None:
        raise NotImplementedError

    def _refresh(
        self, slots: Sequence[Any], obstacles: np.ndarray, goals: np.ndarray, live: np.ndarray
    ) -> None:
        worlds, n = live.shape
        if self._shape != (goals.shape, obstacles.shape):
            self._shape = (goals.shape, obstacles.shape)
            self._goal_of = np.full(goals.shape, -1, dtype=np.int64)
            self._worlds = [None] * worlds
            self._allocate(obstacles, n)
        for w, world in enumerate(slots):
            if self._worlds[w] is not world:
                self._worlds[w] = world
                self._goal_of[w] = -1
                self._new_world(w, obstacles[w])
        stale = live & (self._goal_of != goals).any(axis=-1)
        for w, k in np.argwhere(stale).tolist():
            self._store(w, k, slots[w].distances_to(goals[w, k]))
            self._goal_of[w, k] = goals[w, k]


class CostToGoTeacher(_GoalMaps):
    """The teacher's moves for a stack of worlds, with the cost-to-go maps cached
    (``_GoalMaps``)."""

    def _allocate(self, obstacles: np.ndarray, n: int) -> None:
        self._dist = np.zeros((len(obstacles), n, *obstacles.shape[1:]), dtype=np.int32)

    def _store(self, w: int, k: int, distances: np.ndarray) -> None:
        self._dist[w, k] = distances

    def directions(
        self,
        worlds: Sequence[Any],
        obstacles: np.ndarray,
        moving: np.ndarray,
        robot_grid: np.ndarray,
        positions: np.ndarray,
        goals: np.ndarray,
        live: np.ndarray,
    ) -> np.ndarray:
        """Each robot's move: ``int64 [W, n]``, a direction code (0 up, 1 down, 2 left, 3
        right) or ``STAY`` (also for robots not live).

        Args:
            worlds: The ``World`` of each slot (``distances_to`` gives its maps).
            obstacles: ``bool [W, H, Wd]`` static obstacles.
            moving: ``bool [W, H, Wd]`` moving obstacles' cells.
            robot_grid: ``int64 [W, H, Wd]``, the robot index on each cell, -1 where none.
            positions: ``int64 [W, n, 2]``.
            goals: ``int64 [W, n, 2]``.
            live: ``bool [W, n]``, the robots that act.
        """
        self._refresh(worlds, obstacles, goals, live)
        out = np.empty(live.shape, dtype=np.int64)
        _teacher_kernel(
            np.ascontiguousarray(obstacles),
            np.ascontiguousarray(moving),
            np.ascontiguousarray(robot_grid),
            np.ascontiguousarray(positions),
            np.ascontiguousarray(live),
            self._dist,
            out,
        )
        return out


def directions_to_actions(
    directions: np.ndarray, headings: np.ndarray, action_set: str
) -> np.ndarray:
    """The env actions (``absolute`` or ``relative``) of direction codes or ``STAY``."""
    if action_set == "absolute":
        return np.where(directions == STAY, 0, directions + 1).astype(np.int64)
    shape = directions.shape
    return direction_to_relative(directions.reshape(-1), headings.reshape(-1)).reshape(shape)


class PIBTStateTeacher(_GoalMaps):
    """``pibt_state``: one PIBT step (``mrpp_bench.baselines.pibt``) from the current state,
    with priorities from the robots' cells and fixed tie keys, and no following.

    PIBT's own priorities grow with the time a robot has spent away from its goal, so its
    action depends on the episode's history. Here the robots decide in row-major order of
    their cells (the robot higher up first, then the one further left), so the action depends
    on the state alone, as an expert asked about a learner's states must, and of two robots
    that meet, each can see in its local view which one goes first. It resolves what
    ``cost_to_go`` cannot: head-on meetings (the later robot is pushed aside, by priority
    inheritance). Unlike PIBT, a robot never enters a cell a robot holds at the start of the
    step (it waits a step, and a train of robots moves from its head): a local view shows
    robots but not whether they leave, and a learner taught to follow bumps into robots that
    stay. Cells a moving obstacle holds or may enter next, and the cells of finished robots
    left on the grid (``on_goal="stay"``), are blocked; a robot may always wait, so the
    teacher never collides.

    Measured (``mrpp-bench eval --method pibt_state --episodes 100 --seed 2000000``): 96.6%
    of robots home on Random-32x32-16r, 96.3% on Moving-32x32-16r. Priorities by robot index
    instead bring 100% and 99.6% (fixed for an episode, as PIBT's are under
    ``on_goal="remove"``), but a local-view learner cannot see another robot's index: it
    imitated that teacher to 75% (probes, 60k frames), this one to 90%.
    """

    def __init__(self) -> None:
        super().__init__()
        self._tie: np.ndarray | None = None

    def _allocate(self, obstacles: np.ndarray, n: int) -> None:
        # Per slot, PIBT's tables, made when the slot gets its world (``_new_world``): int64
        # [n, H*W] distances (unreachable H*W + 1, sorted last) and the map's neighbour table.
        self._robots = n
        self._dist: list[np.ndarray] = [np.empty((0, 0), dtype=np.int64)] * len(obstacles)
        self._nbr: list[np.ndarray] = [np.empty((0, 4), dtype=np.int64)] * len(obstacles)

    def _new_world(self, w: int, obstacles: np.ndarray) -> None:
        self._dist[w] = np.full((self._robots, obstacles.size), obstacles.size + 1, dtype=np.int64)
        self._nbr[w] = neighbour_table(obstacles)

    def _store(self, w: int, k: int, distances: np.ndarray) -> None:
        row = distances.ravel()
        self._dist[w][k] = np.where(row < 0, row.size + 1, row)

    def directions(
        self,
        worlds: Sequence[Any],
        obstacles: np.ndarray,
        moving: np.ndarray,
        robot_grid: np.ndarray,
        positions: np.ndarray,
        goals: np.ndarray,
        live: np.ndarray,
    ) -> np.ndarray:
        """As ``CostToGoTeacher.directions``."""
        self._refresh(worlds, obstacles, goals, live)
        count, n = live.shape
        height, width = obstacles.shape[1:]
        if self._tie is None or self._tie.size != height * width:
            # Fixed keys (the same in every episode), so equal-distance cells are ordered
            # without a pattern the map's layout repeats, and the action stays a function of
            # the state.
            self._tie = np.random.default_rng(0).random(height * width)
        threatened = moving.copy()
        threatened[:, 1:] |= moving[:, :-1]
        threatened[:, :-1] |= moving[:, 1:]
        threatened[:, :, 1:] |= moving[:, :, :-1]
        threatened[:, :, :-1] |= moving[:, :, 1:]
        held = robot_grid >= 0
        parked = np.zeros_like(held)  # finished robots still on the grid (on_goal="stay")
        owner = np.where(held, robot_grid, 0)
        parked[held] = ~np.take_along_axis(live, owner.reshape(count, -1), axis=1).reshape(
            owner.shape
        )[held]
        blocked = (obstacles | threatened | parked).reshape(count, -1)
        out = np.full((count, n), STAY, dtype=np.int64)
        scratch_now = np.full(height * width, -1, dtype=np.int64)
        scratch_next = np.full(height * width, -1, dtype=np.int64)
        none = np.zeros(0, dtype=np.int64)
        for w in range(count):
            rows = np.flatnonzero(live[w]).astype(np.int64)
            if not len(rows):
                continue
            now = positions[w, rows, 0] * width + positions[w, rows, 1]
            # Priorities by cell, row-major (the robot higher up, then further left, first):
            # of two robots that meet, either can see which one goes first.
            order = np.argsort(now, kind="stable").astype(np.int64)
            nxt = pibt_step(
                now,
                order,
                rows,
                self._dist[w],
                self._nbr[w],
                blocked[w],
                self._tie,
                none,
                none,
                scratch_now,
                scratch_next,
                NO_AVOID,
            )
            if not len(nxt):  # PIBT found no valid joint step (not expected): all wait
                continue
            # No following: a robot whose cell is held at the start of the step waits instead
            # (that robot may be leaving, but a local view cannot tell; a learner imitating
            # the teacher then never bumps into a robot that stays).
            holder = robot_grid[w].reshape(-1)[nxt]
            nxt = np.where((holder >= 0) & (nxt != now), now, nxt)
            step = nxt - now
            out[w, rows] = np.select(
                [step == -width, step == width, step == -1, step == 1], [0, 1, 2, 3], STAY
            )
        return out


#: The teachers by name (``BatchedGridEnv(expert=...)``, ``TrainSettings.expert``).
TEACHERS: dict[str, type] = {"cost_to_go": CostToGoTeacher, "pibt_state": PIBTStateTeacher}


class _TeacherPolicy(Policy):
    """A teacher played as a method, through PettingZoo, one world at a time."""

    teacher_class: type = CostToGoTeacher
    reads_observations = False  # the teacher reads the env's world

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        super().reset(env, observations, infos, seed)
        self._teacher = self.teacher_class()
        self._index = {name: k for k, name in enumerate(env.unwrapped.possible_agents)}

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        world = self.env.unwrapped.world
        index = self._index
        live = np.zeros(len(index), dtype=bool)
        live[[index[agent] for agent in self.env.agents]] = True
        directions = self._teacher.directions(
            [world],
            world.obstacles[None],
            world.moving_grid[None],
            world.robot_grid[None],
            world.positions[None],
            world.goals[None],
            live[None],
        )
        actions = directions_to_actions(
            directions[0], world.headings, self.env.unwrapped.config.action_set
        )
        return {agent: int(actions[index[agent]]) for agent in self.env.agents}


class CostToGoPolicy(_TeacherPolicy):
    """The ``cost_to_go`` teacher as a method (see the module docstring)."""

    name = "cost_to_go"
    teacher_class = CostToGoTeacher


class PIBTStatePolicy(_TeacherPolicy):
    """The ``pibt_state`` teacher as a method (see ``PIBTStateTeacher``)."""

    name = "pibt_state"
    teacher_class = PIBTStateTeacher
