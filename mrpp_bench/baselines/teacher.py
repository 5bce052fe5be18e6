"""``cost_to_go``: a memoryless expert, the teacher of the DQN's ``demo`` recipe.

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


class CostToGoTeacher:
    """The teacher's moves for a stack of worlds, with the cost-to-go maps cached.

    The maps come from each world's own cache (``World.distances_to``); a robot's row is
    refreshed when its goal changes or its slot holds another ``World`` (a new episode: a new
    map, even where the goals are the same).
    """

    def __init__(self) -> None:
        self._dist: np.ndarray | None = None  # int32 [W, n, H, Wd]
        self._goal_of: np.ndarray | None = None  # [W, n, 2], the goal each row was made for
        self._worlds: list[Any] = []  # the World each slot's rows were made for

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
        slots = worlds
        worlds, n = live.shape
        shape = (worlds, n, *obstacles.shape[1:])
        if self._dist is None or self._dist.shape != shape:
            self._dist = np.zeros(shape, dtype=np.int32)
            self._goal_of = np.full((worlds, n, 2), -1, dtype=np.int64)
            self._worlds = [None] * worlds
        for w, world in enumerate(slots):
            if self._worlds[w] is not world:
                self._goal_of[w] = -1
                self._worlds[w] = world
        stale = live & (self._goal_of != goals).any(axis=-1)
        for w, k in np.argwhere(stale).tolist():
            self._dist[w, k] = slots[w].distances_to(goals[w, k])
            self._goal_of[w, k] = goals[w, k]
        out = np.empty((worlds, n), dtype=np.int64)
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


class CostToGoPolicy(Policy):
    """The ``cost_to_go`` teacher as a method (see the module docstring)."""

    name = "cost_to_go"

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        super().reset(env, observations, infos, seed)
        self._teacher = CostToGoTeacher()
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
