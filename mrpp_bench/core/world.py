"""The grid world and its step rules (``docs/rules.md``, SPEC section 2).

One step, in this order:

1. every moving obstacle picks its next cell (in index order; it never picks a wall, the current
   cell of any moving obstacle, or a cell already picked by an earlier one);
2. every live robot's move gives an intended cell;
3. a robot is blocked (stays, collision) if its intended cell is outside the map or a static
   obstacle (kind ``wall``), or a moving obstacle's current or next cell (kind ``obstacle``; this
   includes swapping with one);
4. robot against robot, to a fixpoint: a robot stays if another robot intends the same cell, if
   it would swap cells with another robot, or if its intended cell holds a robot that stays (kind
   ``robot``). Chains and rotations of three or more where everyone moves go through;
5. a moving obstacle whose next cell now holds a robot stays (``bounce`` also reverses);
6. a robot on its goal is done; ``on_goal="remove"`` takes it off the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrpp_bench.core.config import EnvConfig
from mrpp_bench.core.scenario import Scenario

#: Directions as (d_row, d_col): 0 up, 1 down, 2 left, 3 right.
DIRECTIONS = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.int64)
DIRECTION_NAMES = ("up", "down", "left", "right")
STAY = -1
TURN_LEFT = np.array([2, 3, 1, 0], dtype=np.int64)
TURN_RIGHT = np.array([3, 2, 0, 1], dtype=np.int64)
TURN_BACK = np.array([1, 0, 3, 2], dtype=np.int64)

#: Collision kinds, indexed by the codes in ``StepOutcome.collision``.
COLLISION_KINDS: tuple[str | None, ...] = (None, "wall", "obstacle", "robot")
NO_COLLISION, WALL, OBSTACLE, ROBOT = 0, 1, 2, 3


def initial_headings(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Heading towards the goal along the axis with the larger remaining distance.

    Ties go to the vertical axis, which for the study's upper-right goal means up.
    """
    d_row = goals[:, 0] - starts[:, 0]
    d_col = goals[:, 1] - starts[:, 1]
    vertical = np.where(d_row < 0, 0, 1)
    horizontal = np.where(d_col < 0, 2, 3)
    return np.where(np.abs(d_row) >= np.abs(d_col), vertical, horizontal).astype(np.int64)


def relative_to_direction(actions: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """Relative actions (0 forward, 1 left, 2 right, 3 back, 4 wait) to directions or ``STAY``."""
    out = np.where(
        actions == 0,
        headings,
        np.where(
            actions == 1,
            TURN_LEFT[headings],
            np.where(actions == 2, TURN_RIGHT[headings], TURN_BACK[headings]),
        ),
    )
    return np.where(actions == 4, STAY, out)


def direction_to_relative(directions: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """The relative action that a move in ``directions`` (or ``STAY``) is from ``headings``."""
    rel = np.full(directions.shape, 4, dtype=np.int64)
    moving = directions >= 0
    d, h = directions[moving], headings[moving]
    rel[moving] = np.where(
        d == h, 0, np.where(d == TURN_LEFT[h], 1, np.where(d == TURN_RIGHT[h], 2, 3))
    )
    return rel


@dataclass(frozen=True)
class StepOutcome:
    """What happened to the robots in one step (arrays over all N robots).

    Attributes:
        active: Robots that were live at the start of the step.
        collision: Collision code per robot (index into ``COLLISION_KINDS``; 0 for none).
        reached: Robots that arrived at their goal this step.
        moved: Robots whose cell changed this step.
    """

    active: np.ndarray
    collision: np.ndarray
    reached: np.ndarray
    moved: np.ndarray


class World:
    """Mutable state of one episode: robots, moving obstacles, and the step rules.

    Args:
        config: Rules (``on_goal``, ``collision``, ``moving_model``).
        scenario: Map, starts, goals and moving obstacles.
        rng: Generator for the moving obstacles' random choices.
    """

    def __init__(self, config: EnvConfig, scenario: Scenario, rng: np.random.Generator) -> None:
        self.config = config
        self.scenario = scenario
        self.obstacles = scenario.grid.obstacles
        self.height, self.width = self.obstacles.shape
        self.rng = rng
        self.remove_on_goal = config.on_goal == "remove"
        self.terminate_on_collision = config.collision == "terminate"
        self.random_walk = config.moving_model == "random_walk"
        n = len(scenario.starts)
        self.num_robots = n
        self.positions = scenario.starts.copy()
        self.goals = scenario.goals.copy()
        self.headings = initial_headings(self.positions, self.goals)
        self.live = np.ones(n, dtype=bool)
        self.on_grid = np.ones(n, dtype=bool)
        self.reached = np.zeros(n, dtype=bool)
        self.steps = np.zeros(n, dtype=np.int64)
        self.t = 0
        self.robot_grid = np.full((self.height, self.width), -1, dtype=np.int64)
        self.robot_grid[self.positions[:, 0], self.positions[:, 1]] = np.arange(n)
        self.moving_positions = scenario.moving_cells.copy()
        self.moving_dirs = scenario.moving_dirs.copy()
        self.moving_grid = np.zeros((self.height, self.width), dtype=bool)
        if len(self.moving_positions):
            self.moving_grid[self.moving_positions[:, 0], self.moving_positions[:, 1]] = True
        self._arange = np.arange(n)

    # -- step 1 -----------------------------------------------------------------------------
    def _passable_for_obstacle(self, r: int, c: int, claimed: np.ndarray) -> bool:
        return (
            0 <= r < self.height
            and 0 <= c < self.width
            and not self.obstacles[r, c]
            and not self.moving_grid[r, c]
            and not claimed[r, c]
        )

    def _plan_moving(self) -> np.ndarray:
        """Next cell of every moving obstacle (step 1); may update bounce directions."""
        nxt = self.moving_positions.copy()
        if not len(nxt):
            return nxt
        claimed = np.zeros((self.height, self.width), dtype=bool)
        for m in range(len(nxt)):
            r, c = int(nxt[m, 0]), int(nxt[m, 1])
            if self.random_walk:
                options = [(r, c)]
                for dr, dc in DIRECTIONS.tolist():
                    if self._passable_for_obstacle(r + dr, c + dc, claimed):
                        options.append((r + dr, c + dc))
                nr, nc = options[int(self.rng.integers(len(options)))]
            else:
                d = int(self.moving_dirs[m])
                nr, nc = r + DIRECTIONS[d, 0], c + DIRECTIONS[d, 1]
                if not self._passable_for_obstacle(nr, nc, claimed):
                    d = int(TURN_BACK[d])
                    self.moving_dirs[m] = d
                    nr, nc = r + DIRECTIONS[d, 0], c + DIRECTIONS[d, 1]
                    if not self._passable_for_obstacle(nr, nc, claimed):
                        nr, nc = r, c
            claimed[nr, nc] = True
            nxt[m] = (nr, nc)
        return nxt

    # -- the whole step ---------------------------------------------------------------------
    def step(self, directions: np.ndarray) -> StepOutcome:
        """Advance one step.

        Args:
            directions: ``int64 (N,)`` move per robot: 0 up, 1 down, 2 left, 3 right or ``STAY``
                (-1). Entries of robots that are not live are ignored.
        """
        n = self.num_robots
        active = self.live.copy()
        collision = np.zeros(n, dtype=np.int64)
        directions = np.where(active, directions, STAY)

        # 1. moving obstacles pick their next cells.
        moving_next = self._plan_moving()
        if len(moving_next):
            moving_next_grid = np.zeros((self.height, self.width), dtype=bool)
            moving_next_grid[moving_next[:, 0], moving_next[:, 1]] = True
        # Headings turn even when the move is then blocked: the robot turns, then tries.
        wants = directions >= 0
        self.headings = np.where(wants, directions, self.headings)

        # 2. intended cells.
        pos = self.positions
        target = pos + DIRECTIONS[np.maximum(directions, 0)] * wants[:, None]

        # 3. walls, map edge and moving obstacles.
        tr, tc = target[:, 0], target[:, 1]
        inside = (tr >= 0) & (tr < self.height) & (tc >= 0) & (tc < self.width)
        cr, cc = np.where(inside, tr, 0), np.where(inside, tc, 0)
        wall = wants & (~inside | self.obstacles[cr, cc])
        collision[wall] = WALL
        movers = wants & ~wall
        if len(moving_next):
            hit = movers & (self.moving_grid[cr, cc] | moving_next_grid[cr, cc])
            collision[hit] = OBSTACLE
            movers &= ~hit

        # 4. robot against robot, to a fixpoint.
        if movers.any():
            self._resolve_robots(movers, cr, cc, collision)
        moved = movers  # _resolve_robots clears the movers that had to stay

        # Apply robot moves.
        if moved.any():
            idx = np.flatnonzero(moved)
            self.robot_grid[pos[idx, 0], pos[idx, 1]] = -1
            pos[idx, 0] = cr[idx]
            pos[idx, 1] = cc[idx]
            self.robot_grid[pos[idx, 0], pos[idx, 1]] = idx

        # 5. moving obstacles blocked by a robot stay (bounce reverses).
        if len(moving_next):
            stopped = self.robot_grid[moving_next[:, 0], moving_next[:, 1]] >= 0
            if stopped.any():
                moving_next[stopped] = self.moving_positions[stopped]
                if not self.random_walk:
                    self.moving_dirs[stopped] = TURN_BACK[self.moving_dirs[stopped]]
            self.moving_grid[self.moving_positions[:, 0], self.moving_positions[:, 1]] = False
            self.moving_positions = moving_next
            self.moving_grid[moving_next[:, 0], moving_next[:, 1]] = True

        # 6. arrivals, then the per-robot clocks.
        self.t += 1
        self.steps[active] += 1
        reached = active & (pos[:, 0] == self.goals[:, 0]) & (pos[:, 1] == self.goals[:, 1])
        if reached.any():
            self.reached |= reached
            self.live &= ~reached
            if self.remove_on_goal:
                idx = np.flatnonzero(reached)
                self.robot_grid[pos[idx, 0], pos[idx, 1]] = -1
                self.on_grid[idx] = False
        if self.terminate_on_collision:
            self.live &= ~(active & (collision > 0) & ~reached)
        return StepOutcome(active=active, collision=collision, reached=reached, moved=moved)

    def _resolve_robots(
        self, movers: np.ndarray, tr: np.ndarray, tc: np.ndarray, collision: np.ndarray
    ) -> None:
        """Step 4: clear ``movers`` entries of robots stopped by other robots (in place)."""
        width = self.width
        flat_target = tr * width + tc
        pos_flat = self.positions[:, 0] * width + self.positions[:, 1]
        mover_idx = np.flatnonzero(movers)
        # Vertex conflicts: two or more movers intend the same cell.
        targets = flat_target[mover_idx]
        _, inverse, counts = np.unique(targets, return_inverse=True, return_counts=True)
        stopped = mover_idx[counts[inverse] > 1]
        # Swaps: i intends j's cell while j intends i's.
        occupant = self.robot_grid[tr, tc]
        occ = occupant[mover_idx]
        has = occ >= 0
        swap = np.zeros(mover_idx.size, dtype=bool)
        swap[has] = movers[occ[has]] & (flat_target[occ[has]] == pos_flat[mover_idx[has]])
        stopped = np.concatenate([stopped, mover_idx[swap]])
        movers[stopped] = False
        collision[stopped] = ROBOT
        # Following into a cell whose robot stays: propagate until nothing changes.
        while True:
            idx = np.flatnonzero(movers)
            occ = occupant[idx]
            blocked = idx[(occ >= 0) & ~movers[np.maximum(occ, 0)]]
            if blocked.size == 0:
                return
            movers[blocked] = False
            collision[blocked] = ROBOT
