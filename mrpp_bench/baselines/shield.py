"""A collision shield for policies that score their actions: PIBT over the policy's own
ranking (CS-PIBT, Veerapaneni et al., ICAPS 2024).

A learned policy's robots decide alone, so two of them may step into one cell, swap, or walk
into a robot that stays; under the env's rules each such robot collides and stays put
(``docs/rules.md``, step 4), and two greedy robots that want one cell do so every step until
the step limit. The shield turns each robot's scores of the five actions into a preference
order over the cells they lead to and runs one PIBT step (``mrpp_bench.baselines.pibt``) with
that order in place of PIBT's distances: robots decide in PIBT's priority order (a robot's
priority grows by one every step it ends off its goal, so one kept away eventually goes first),
a robot takes its most preferred cell that no robot with higher priority took, and pushes a
robot standing there to that robot's next preference. What it returns is collision free among
robots under the env's rules, and the robots' own choices whenever those already were:

- staying is ranked by the robot's best action that leaves it in place (waiting, or a bump into
  a wall or the map's edge, which turns a robot of the relative action set); a robot the shield
  keeps in place waits, unless a bump was its own first choice (so the shield never makes a wall
  collision the network did not choose);
- cells of robots that stay for good (finished under ``on_goal="stay"``, or stopped by
  ``collision="terminate"``) are never entered;
- the cells a moving obstacle holds or enters next are never entered, so an obstacle cannot stop
  a robot another one follows: under ``moving_model="bounce"`` its next cell is known (the
  rules' step 1, from its heading), under ``"random_walk"`` every neighbour may be (as the online
  ``pibt`` method blocks them).

It reads the world's state (positions, headings, goals, obstacles): it is centralised, as any
conflict resolution between robots is. Deterministic: ties between equal scores go to the
lower action index.
"""

from __future__ import annotations

import numba
import numpy as np

from mrpp_bench.baselines.pibt import initial_priorities, neighbour_table, pibt_step
from mrpp_bench.core.world import (
    DIRECTIONS,
    TURN_BACK,
    TURN_LEFT,
    TURN_RIGHT,
    World,
    _obstacle_may_enter,
)

#: A rank no candidate cell has (cells a robot cannot reach this step).
_UNRANKED = np.iinfo(np.int64).max // 2
#: ``[heading, relative action 0..3]``: the direction (up, down, left, right) it moves in.
_RELATIVE_MOVES = np.stack([np.arange(4), TURN_LEFT, TURN_RIGHT, TURN_BACK], axis=1).astype(
    np.int64
)


@numba.njit(cache=True, nogil=True)
def _shield_kernel(
    scores,
    live,
    on_grid,
    positions,
    headings,
    goals,
    moving_grid,
    obstacles,
    moving_positions,
    moving_dirs,
    random_walk,
    relative,
    turn,
    nbr,
    prio,
    rank,
    blocked,
    tie,
    occ_now,
    occ_nxt,
    actions,
):  # pragma: no cover (compiled; tested through PIBTShield)
    width = moving_grid.shape[1]
    n = live.shape[0]
    for i in range(n):
        if on_grid[i] and not live[i]:
            blocked[positions[i, 0] * width + positions[i, 1]] = True
    next_cells = moving_positions.copy()
    for k in range(moving_positions.shape[0]):
        r, c = moving_positions[k, 0], moving_positions[k, 1]
        blocked[r * width + c] = True
        if random_walk:
            for d in range(4):
                v = nbr[r * width + c, d]
                if v >= 0:
                    blocked[v] = True
            continue
        # Bounce: ahead, else back, else stay (step 1 of the rules, in index order).
        d = moving_dirs[k]
        nr, nc = r + DIRECTIONS[d, 0], c + DIRECTIONS[d, 1]
        if not _obstacle_may_enter(obstacles, moving_grid, next_cells, k, nr, nc):
            d = TURN_BACK[d]
            nr, nc = r + DIRECTIONS[d, 0], c + DIRECTIONS[d, 1]
            if not _obstacle_may_enter(obstacles, moving_grid, next_cells, k, nr, nc):
                nr, nc = r, c
        next_cells[k, 0], next_cells[k, 1] = nr, nc
        blocked[nr * width + nc] = True
    robots = np.flatnonzero(live)
    m = robots.shape[0]
    now = np.empty(m, dtype=np.int64)
    leads = np.empty((m, 5), dtype=np.int64)  # the cell each action leads to
    top = np.empty(m, dtype=np.int64)  # each robot's own choice
    for k in range(m):
        i = robots[k]
        here = positions[i, 0] * width + positions[i, 1]
        now[k] = here
        for a in range(5):
            # Relative: 0-3 move (forward, left, right, back), 4 waits; absolute: 0 stays.
            d = (turn[headings[i], a] if a < 4 else -1) if relative else a - 1
            if d < 0:
                leads[k, a] = here
                continue
            v = nbr[here, d]
            # A wall or the edge: the robot stays (a bump). PIBT never offers blocked cells.
            leads[k, a] = here if v < 0 else v
        # Rank the actions by score (higher first, lower index on ties); a cell's rank is its
        # best action's.
        order = np.argsort(-scores[i], kind="mergesort")
        top[k] = order[0]
        for position in range(5):
            v = leads[k, order[position]]
            if rank[k, v] > position:
                rank[k, v] = position
    by_priority = np.argsort(-prio[robots], kind="mergesort")
    rows = np.arange(m)
    none = np.empty(0, dtype=np.int64)
    nxt = pibt_step(
        now, by_priority, rows, rank, nbr, blocked, tie, none, none, occ_now, occ_nxt, none
    )
    wait = 4 if relative else 0
    for k in range(m):
        i = robots[k]
        if leads[k, top[k]] == nxt[k]:
            actions[i] = top[k]  # its own choice (a bump into a wall included)
        elif nxt[k] == now[k]:
            actions[i] = wait  # kept in place: waiting, never a bump it did not choose
        else:
            for a in range(5):  # the one move into that cell
                if leads[k, a] == nxt[k]:
                    actions[i] = a
        goal = goals[i, 0] * width + goals[i, 1]
        prio[i] = prio[i] - np.floor(prio[i]) if nxt[k] == goal else prio[i] + 1.0
        for a in range(5):
            rank[k, leads[k, a]] = _UNRANKED
    blocked[:] = False


class PIBTShield:
    """The shield of one episode: made on its world at the episode's start (``DQNPolicy``
    makes one at every ``reset``), then asked for ``actions`` every step.

    Args:
        world: The episode's world (``env.unwrapped.world``), read at every step.
        relative: The env's action set is ``relative``.
    """

    def __init__(self, world: World, relative: bool) -> None:
        self.world = world
        self.relative = bool(relative)
        height, width = world.obstacles.shape
        n = world.num_robots
        self._nbr = neighbour_table(world.obstacles)
        # PIBT's fractional starting priorities: robots farther from their goals first.
        self._prio = initial_priorities(world.goal_lb.astype(np.float64))
        self._rank = np.full((n, height * width), _UNRANKED, dtype=np.int64)
        self._blocked = np.zeros(height * width, dtype=np.bool_)
        self._tie = np.zeros(height * width, dtype=np.float64)
        self._occ_now = np.full(height * width, -1, dtype=np.int64)
        self._occ_nxt = np.full(height * width, -1, dtype=np.int64)

    def actions(self, scores: np.ndarray) -> np.ndarray:
        """``int64 (N,)`` actions, collision free among robots, from ``(N, 5)`` action scores
        (higher preferred; rows of robots not live are ignored, their actions are 0)."""
        world = self.world
        scores = np.ascontiguousarray(scores, dtype=np.float64)
        if scores.shape != (world.num_robots, 5):
            raise ValueError(
                f"scores of shape {scores.shape}: give one row of 5 per robot "
                f"({world.num_robots}, 5)"
            )
        out = np.zeros(world.num_robots, dtype=np.int64)
        _shield_kernel(
            scores,
            world.live,
            world.on_grid,
            world.positions,
            world.headings,
            world.goals,
            world.moving_grid,
            world.obstacles,
            world.moving_positions,
            world.moving_dirs,
            world.random_walk,
            self.relative,
            _RELATIVE_MOVES,
            self._nbr,
            self._prio,
            self._rank,
            self._blocked,
            self._tie,
            self._occ_now,
            self._occ_nxt,
            out,
        )
        return out
