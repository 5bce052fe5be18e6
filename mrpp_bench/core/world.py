"""The grid world and its step rules (``docs/rules.md``).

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
6. a robot on its goal has arrived: it is done (``on_goal="remove"`` takes it off the grid,
   ``"stay"`` leaves it there), or with ``on_goal="next"`` (lifelong) it stays live and gets its
   next goal from its own stream (``GoalStreams``) at once. With ``on_goal="nothing"``
   (classical MAPF) an arrival ends nothing: the robot stays live and may leave its goal and
   come back; when every robot stands on its goal at the end of a step, the instance is solved
   and every robot is done at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from mrpp_bench.core.config import EnvConfig
from mrpp_bench.core.scenario import GoalStreams, Scenario
from mrpp_bench.core.search import bfs_distances, pair_distances

#: Directions as (d_row, d_col): 0 up, 1 down, 2 left, 3 right.
DIRECTIONS = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.int64)
DIRECTION_NAMES = ("up", "down", "left", "right")
#: What each action index does, by ``action_set``.
ACTION_NAMES: dict[str, tuple[str, ...]] = {
    "absolute": ("stay", *DIRECTION_NAMES),
    "relative": (
        "forward",
        "turn left and move",
        "turn right and move",
        "turn back and move",
        "wait",
    ),
}
#: Heading codes as they appear in ``info["heading"]`` (index into ``DIRECTION_NAMES``).
HEADING_UP, HEADING_DOWN, HEADING_LEFT, HEADING_RIGHT = 0, 1, 2, 3
STAY = -1
TURN_LEFT = np.array([2, 3, 1, 0], dtype=np.int64)
TURN_RIGHT = np.array([3, 2, 0, 1], dtype=np.int64)
TURN_BACK = np.array([1, 0, 3, 2], dtype=np.int64)
# Copies the compiled kernels freeze (numba reads module arrays as constants).
_TURN_LEFT, _TURN_RIGHT, _TURN_BACK = TURN_LEFT.copy(), TURN_RIGHT.copy(), TURN_BACK.copy()

#: Collision kinds, indexed by the codes in ``StepOutcome.collision`` and ``info["collided"]``.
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
    actions, headings = np.broadcast_arrays(
        np.asarray(actions, dtype=np.int64), np.asarray(headings, dtype=np.int64)
    )
    flat = _relative_to_direction(actions.ravel(), headings.ravel())
    return flat.reshape(actions.shape)


@numba.njit(cache=True, nogil=True)
def _relative_to_direction(actions: np.ndarray, headings: np.ndarray) -> np.ndarray:
    # Compiled: called every step, where numpy's where-chains cost more than the world step.
    out = np.empty(actions.shape[0], dtype=np.int64)
    for i in range(actions.shape[0]):
        a, h = actions[i], headings[i]
        if a == 4:
            out[i] = STAY
        elif a == 0:
            out[i] = h
        elif a == 1:
            out[i] = _TURN_LEFT[h]
        elif a == 2:
            out[i] = _TURN_RIGHT[h]
        else:
            out[i] = _TURN_BACK[h]
    return out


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

    The rules run in one compiled kernel (``_step_kernel``) over plain arrays; this class owns
    the arrays and is what observations, rewards and renderers read.

    Args:
        config: Rules (``on_goal``, ``collision``, ``moving_model``).
        scenario: Map, starts, goals and moving obstacles.
        rng: Generator for the moving obstacles' random choices.
        goal_seed: With ``on_goal="next"``, the seed of the robots' goal streams (one child
            per robot); by default a child of ``rng``'s seed sequence, so the goals follow
            the reset seed and never the actions.

    Attributes (besides the positions and flags): ``reached`` (arrived; with
    ``on_goal="nothing"``, on its goal now), ``arrival_t`` (the step of the latest arrival),
    ``goal_issued`` (the step each robot's
    current goal was issued, 0 for the first), ``goal_lb`` (its lower bound: the BFS distance
    from the robot's cell then; for the first goal the scenario's L*) and ``goals_reached``
    (arrivals so far; at most 1 unless ``on_goal="next"``).
    """

    def __init__(
        self,
        config: EnvConfig,
        scenario: Scenario,
        rng: np.random.Generator,
        goal_seed: np.random.SeedSequence | None = None,
    ) -> None:
        self.config = config
        self.scenario = scenario
        self.obstacles = np.ascontiguousarray(scenario.grid.obstacles)
        self.height, self.width = self.obstacles.shape
        self.rng = rng
        self.remove_on_goal = config.on_goal == "remove"
        self.next_goal = config.on_goal == "next"
        self.classical = config.on_goal == "nothing"
        self.terminate_on_collision = config.collision == "terminate"
        self.random_walk = config.moving_model == "random_walk"
        n = len(scenario.starts)
        self.num_robots = n
        self.positions = np.array(scenario.starts, dtype=np.int64).reshape(-1, 2)
        self.goals = np.array(scenario.goals, dtype=np.int64).reshape(-1, 2)
        self.headings = initial_headings(self.positions, self.goals)
        self.live = np.ones(n, dtype=bool)
        self.on_grid = np.ones(n, dtype=bool)
        # Classical MAPF: ``reached`` is "on its goal now" (a robot may start there).
        self.reached = (self.positions == self.goals).all(axis=1) & self.classical
        self.steps = np.zeros(n, dtype=np.int64)
        #: The step of each robot's latest arrival on its goal (classical MAPF: its cost while
        #: it stays there; 0 for a robot that starts on it).
        self.arrival_t = np.zeros(n, dtype=np.int64)
        self.goal_issued = np.zeros(n, dtype=np.int64)
        self.goal_lb = np.array(scenario.optimal_lengths, dtype=np.int64).reshape(n)
        self.goals_reached = np.zeros(n, dtype=np.int64)
        self.goal_streams: GoalStreams | None = None
        if self.next_goal:
            if goal_seed is None:
                goal_seed = rng.bit_generator.seed_seq.spawn(1)[0]
            self.goal_streams = GoalStreams(config, scenario, goal_seed)
        self.t = 0
        self.robot_grid = np.full((self.height, self.width), -1, dtype=np.int64)
        self.robot_grid[self.positions[:, 0], self.positions[:, 1]] = np.arange(n)
        self.moving_positions = np.array(scenario.moving_cells, dtype=np.int64).reshape(-1, 2)
        self.moving_dirs = np.array(scenario.moving_dirs, dtype=np.int64)
        self.moving_grid = np.zeros((self.height, self.width), dtype=bool)
        if len(self.moving_positions):
            self.moving_grid[self.moving_positions[:, 0], self.moving_positions[:, 1]] = True
        # Scratch for the vertex-conflict count; the kernel leaves it all zero.
        self._target_count = np.zeros((self.height, self.width), dtype=np.int64)
        self._no_draws = np.zeros(len(self.moving_positions), dtype=np.float64)
        self._distance_maps: dict[tuple[int, int], np.ndarray] = {}

    def distances_to(self, goal: tuple[int, int]) -> np.ndarray:
        """``int32 (H, W)`` breadth-first step distance from every cell to ``goal`` on this
        episode's static map (-1 where unreachable), computed once per goal and kept (what
        the guidance channels and the ``cost_to_go`` teacher read; do not write to it)."""
        key = (int(goal[0]), int(goal[1]))
        found = self._distance_maps.get(key)
        if found is None:
            found = self._distance_maps[key] = bfs_distances(self.obstacles, key)
        return found

    def step(self, directions: np.ndarray) -> StepOutcome:
        """Advance one step.

        Args:
            directions: ``int64 (N,)`` move per robot: 0 up, 1 down, 2 left, 3 right or ``STAY``
                (-1). Entries of robots that are not live are ignored.
        """
        n = self.num_robots
        active = self.live.copy()
        collision = np.zeros(n, dtype=np.int64)
        moved = np.zeros(n, dtype=bool)
        reached = np.zeros(n, dtype=bool)
        m = len(self.moving_positions)
        # Random-walk choices are drawn here, one uniform per obstacle, so the kernel is pure.
        draws = self.rng.random(m) if self.random_walk and m else self._no_draws
        _step_kernel(
            self.obstacles,
            self.robot_grid,
            self.moving_grid,
            self._target_count,
            self.positions,
            self.goals,
            self.headings,
            self.live,
            self.on_grid,
            self.steps,
            np.ascontiguousarray(directions, dtype=np.int64),
            self.moving_positions,
            self.moving_dirs,
            draws,
            self.random_walk,
            self.remove_on_goal,
            self.next_goal,
            self.classical,
            self.terminate_on_collision,
            self.reached,
            self.arrival_t,
            collision,
            moved,
            reached,
        )
        self.reached |= reached
        self.t += 1
        self._after_arrivals(reached)
        return StepOutcome(active=active, collision=collision, reached=reached, moved=moved)

    def _after_arrivals(self, reached: np.ndarray) -> None:
        """Count the arrivals of a step; with ``on_goal="next"`` issue the next goals."""
        if not reached.any():
            return
        self.goals_reached += reached
        if self.goal_streams is None:
            return
        robots = np.flatnonzero(reached)
        for i in robots.tolist():
            self.goals[i] = self.goal_streams.draw(i, self.goals[i])
        self.goal_issued[robots] = self.t
        # The robots stand on the goals they reached: the bound is from there.
        self.goal_lb[robots] = pair_distances(
            self.obstacles, self.positions[robots], self.goals[robots]
        )


_DR = DIRECTIONS[:, 0].copy()
_DC = DIRECTIONS[:, 1].copy()
_BACK = TURN_BACK.copy()


@numba.njit(cache=True, nogil=True)
def _obstacle_may_enter(obstacles, moving_grid, next_cells, m, r, c):
    """Step 1 test: inside, no wall, no moving obstacle now, not picked by obstacles 0..m-1."""
    height, width = obstacles.shape
    if r < 0 or r >= height or c < 0 or c >= width:
        return False
    if obstacles[r, c] or moving_grid[r, c]:
        return False
    for k in range(m):  # noqa: SIM110 (a loop: numba compiles no generators)
        if next_cells[k, 0] == r and next_cells[k, 1] == c:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _step_kernel(
    obstacles,
    robot_grid,
    moving_grid,
    target_count,
    positions,
    goals,
    headings,
    live,
    on_grid,
    steps,
    directions,
    moving_positions,
    moving_dirs,
    draws,
    random_walk,
    remove_on_goal,
    next_goal,
    classical,
    terminate_on_collision,
    at_goal,
    arrival_t,
    collision,
    moved,
    reached,
):
    height, width = obstacles.shape
    n = positions.shape[0]
    m_count = moving_positions.shape[0]

    # 1. moving obstacles pick their next cells, in index order.
    next_cells = moving_positions.copy()
    for m in range(m_count):
        r, c = moving_positions[m, 0], moving_positions[m, 1]
        if random_walk:
            options = 1
            for d in range(4):
                if _obstacle_may_enter(
                    obstacles, moving_grid, next_cells, m, r + _DR[d], c + _DC[d]
                ):
                    options += 1
            pick = min(int(draws[m] * options), options - 1)
            if pick > 0:
                seen = 0
                for d in range(4):
                    nr, nc = r + _DR[d], c + _DC[d]
                    if _obstacle_may_enter(obstacles, moving_grid, next_cells, m, nr, nc):
                        seen += 1
                        if seen == pick:
                            next_cells[m, 0], next_cells[m, 1] = nr, nc
                            break
        else:
            d = moving_dirs[m]
            nr, nc = r + _DR[d], c + _DC[d]
            if not _obstacle_may_enter(obstacles, moving_grid, next_cells, m, nr, nc):
                d = _BACK[d]
                moving_dirs[m] = d
                nr, nc = r + _DR[d], c + _DC[d]
                if not _obstacle_may_enter(obstacles, moving_grid, next_cells, m, nr, nc):
                    nr, nc = r, c
            next_cells[m, 0], next_cells[m, 1] = nr, nc

    # 2. and 3. intended cells; walls, the map edge and moving obstacles block.
    target = positions.copy()
    mover = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if not live[i] or directions[i] < 0:
            continue
        d = directions[i]
        headings[i] = d  # the robot turns even when the move is then blocked
        tr, tc = positions[i, 0] + _DR[d], positions[i, 1] + _DC[d]
        if tr < 0 or tr >= height or tc < 0 or tc >= width or obstacles[tr, tc]:
            collision[i] = 1  # wall
            continue
        hit = moving_grid[tr, tc]
        for k in range(m_count):
            if next_cells[k, 0] == tr and next_cells[k, 1] == tc:
                hit = True
        if hit:
            collision[i] = 2  # obstacle
            continue
        target[i, 0], target[i, 1] = tr, tc
        mover[i] = True

    # 4. robot against robot. Vertex conflicts and swaps first, then "the robot in my target
    # cell stays" until nothing changes.
    for i in range(n):
        if mover[i]:
            target_count[target[i, 0], target[i, 1]] += 1
    stop = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if not mover[i]:
            continue
        tr, tc = target[i, 0], target[i, 1]
        if target_count[tr, tc] > 1:
            stop[i] = True
        j = robot_grid[tr, tc]
        if (
            j >= 0
            and mover[j]
            and target[j, 0] == positions[i, 0]
            and target[j, 1] == positions[i, 1]
        ):
            stop[i] = True
    for i in range(n):
        if mover[i]:
            target_count[target[i, 0], target[i, 1]] = 0
        if stop[i]:
            mover[i] = False
            collision[i] = 3  # robot
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if not mover[i]:
                continue
            j = robot_grid[target[i, 0], target[i, 1]]
            if j >= 0 and not mover[j]:
                mover[i] = False
                collision[i] = 3
                changed = True

    # Apply the moves: clear every mover's old cell before writing the new ones (chains).
    for i in range(n):
        if mover[i]:
            robot_grid[positions[i, 0], positions[i, 1]] = -1
    for i in range(n):
        if mover[i]:
            positions[i, 0], positions[i, 1] = target[i, 0], target[i, 1]
            robot_grid[target[i, 0], target[i, 1]] = i
            moved[i] = True

    # 5. a moving obstacle whose next cell now holds a robot stays (bounce reverses).
    for m in range(m_count):
        r, c = moving_positions[m, 0], moving_positions[m, 1]
        nr, nc = next_cells[m, 0], next_cells[m, 1]
        if (nr != r or nc != c) and robot_grid[nr, nc] >= 0:
            next_cells[m, 0], next_cells[m, 1] = r, c
            if not random_walk:
                moving_dirs[m] = _BACK[moving_dirs[m]]
        moving_grid[r, c] = False
    for m in range(m_count):
        moving_positions[m, 0], moving_positions[m, 1] = next_cells[m, 0], next_cells[m, 1]
        moving_grid[next_cells[m, 0], next_cells[m, 1]] = True

    # 6. arrivals and the per-robot clocks.
    if classical:
        # Classical MAPF: nobody leaves; ``at_goal`` follows who stands on a goal, an arrival
        # is a step onto it, and the instance ends for all once everyone stands on theirs.
        solved = True
        for i in range(n):
            if live[i]:
                steps[i] += 1
            on = positions[i, 0] == goals[i, 0] and positions[i, 1] == goals[i, 1]
            if on and not at_goal[i]:
                reached[i] = True
                arrival_t[i] = steps[i]
            at_goal[i] = on
            if not on:
                solved = False
            if live[i] and terminate_on_collision and collision[i] > 0:
                live[i] = False  # stopped for good where it stands (home or not)
        if solved:
            for i in range(n):
                live[i] = False
        return
    for i in range(n):
        if not live[i]:
            continue
        steps[i] += 1
        if positions[i, 0] == goals[i, 0] and positions[i, 1] == goals[i, 1]:
            reached[i] = True
            arrival_t[i] = steps[i]
            if next_goal:
                continue  # lifelong: it stays live; World gives it its next goal
            live[i] = False
            if remove_on_goal:
                robot_grid[positions[i, 0], positions[i, 1]] = -1
                on_grid[i] = False
        elif terminate_on_collision and collision[i] > 0:
            live[i] = False


#: The ``World`` arrays ``StackedWorlds`` holds one row of per world (besides the moving ones).
_STACKED = (
    "obstacles",
    "robot_grid",
    "moving_grid",
    "positions",
    "goals",
    "headings",
    "live",
    "on_grid",
    "reached",
    "steps",
    "goal_issued",
    "goal_lb",
    "goals_reached",
    "arrival_t",
)
#: The config fields the step rules read (``StackedWorlds`` steps worlds that agree on them).
_STEP_RULES = ("moving_model", "on_goal", "collision")


class StackedWorlds:
    """The state of several worlds on maps of one size, in stacked arrays, stepped in one call.

    ``bind(i, world)`` copies a world's state into row ``i`` and makes the world's arrays
    views of that row, so the ``World`` (its ``step``, observations, renderers) and the stack
    always agree. ``step`` then runs ``World.step``'s rules for every chosen world in one
    compiled loop: the same kernel, the same random draws in the same order, so the same
    outcome, bit for bit, as calling ``World.step`` world by world (without its per-call
    Python and allocations, which cost more than the rules on 32x32 maps).

    Args:
        config: The rules of every world (``on_goal``, ``collision``, ``moving_model``).
        num_worlds: Rows of the stack.
        height: Map rows of every world.
        width: Map columns of every world.
        num_robots: Robots of every world.
    """

    def __init__(
        self, config: EnvConfig, num_worlds: int, height: int, width: int, num_robots: int
    ) -> None:
        w, h, wd, n = num_worlds, height, width, num_robots
        self.config = config
        self.random_walk = config.moving_model == "random_walk"
        self.remove_on_goal = config.on_goal == "remove"
        self.next_goal = config.on_goal == "next"
        self.classical = config.on_goal == "nothing"
        self.terminate_on_collision = config.collision == "terminate"
        self.num_worlds, self.shape, self.num_robots = w, (h, wd), n
        self.worlds: list[World | None] = [None] * w
        self.obstacles = np.zeros((w, h, wd), dtype=bool)
        self.robot_grid = np.full((w, h, wd), -1, dtype=np.int64)
        self.moving_grid = np.zeros((w, h, wd), dtype=bool)
        self.target_count = np.zeros((w, h, wd), dtype=np.int64)
        self.positions = np.zeros((w, n, 2), dtype=np.int64)
        self.goals = np.zeros((w, n, 2), dtype=np.int64)
        self.headings = np.zeros((w, n), dtype=np.int64)
        self.live = np.zeros((w, n), dtype=bool)
        self.on_grid = np.zeros((w, n), dtype=bool)
        self.reached = np.zeros((w, n), dtype=bool)
        self.steps = np.zeros((w, n), dtype=np.int64)
        self.goal_issued = np.zeros((w, n), dtype=np.int64)
        self.goal_lb = np.zeros((w, n), dtype=np.int64)
        self.goals_reached = np.zeros((w, n), dtype=np.int64)
        self.arrival_t = np.zeros((w, n), dtype=np.int64)
        self.moving_counts = np.zeros(w, dtype=np.int64)
        self._allocate_moving(0)
        # Per-step outcome, over every world (zero for worlds not stepped).
        self.collision = np.zeros((w, n), dtype=np.int64)
        self.moved = np.zeros((w, n), dtype=bool)
        self.step_reached = np.zeros((w, n), dtype=bool)

    def _allocate_moving(self, capacity: int) -> None:
        self.moving_positions = np.zeros((self.num_worlds, capacity, 2), dtype=np.int64)
        self.moving_dirs = np.zeros((self.num_worlds, capacity), dtype=np.int64)
        self.draws = np.zeros((self.num_worlds, capacity), dtype=np.float64)

    def bind(self, i: int, world: World) -> None:
        """Put ``world`` in row ``i`` (its arrays become views of the row).

        The world bound there before gets private copies of its arrays: it keeps its final
        state (what metrics and recordings read after the episode) and no longer follows the
        row.
        """
        if (world.height, world.width) != self.shape or world.num_robots != self.num_robots:
            raise ValueError(
                f"world {i} is {world.height}x{world.width} with {world.num_robots} robots; "
                f"the stack holds {self.shape[0]}x{self.shape[1]} maps with {self.num_robots} "
                "robots: stack only worlds of one map size and robot count"
            )
        differ = [
            f"{name}={getattr(world.config, name)!r} (the stack's: {getattr(self.config, name)!r})"
            for name in _STEP_RULES
            if getattr(world.config, name) != getattr(self.config, name)
        ]
        if differ:
            raise ValueError(
                f"world {i} follows other rules than the stack: {', '.join(differ)}; stack "
                "only worlds of one config"
            )
        elsewhere = [k for k, other in enumerate(self.worlds) if other is world and k != i]
        if elsewhere:
            raise ValueError(
                f"this World is bound to row {elsewhere[0]} already; a World lives in one row "
                "(bind a new World, e.g. from the env's reset, to each row)"
            )
        previous = self.worlds[i]
        if previous is not None and previous is not world:
            for name in (*_STACKED, "moving_positions", "moving_dirs", "_target_count"):
                setattr(previous, name, getattr(previous, name).copy())
        m = len(world.moving_positions)
        if m > self.moving_positions.shape[1]:
            # Room for more moving obstacles: copy every bound world over, then re-view them.
            old_positions, old_dirs = self.moving_positions, self.moving_dirs
            self._allocate_moving(m)
            held = old_positions.shape[1]
            self.moving_positions[:, :held] = old_positions
            self.moving_dirs[:, :held] = old_dirs
            for k, other in enumerate(self.worlds):
                if other is not None and k != i:
                    self._attach(k, other)
        self.worlds[i] = world
        self.moving_counts[i] = m
        for name in _STACKED:
            getattr(self, name)[i] = getattr(world, name)
        self.target_count[i] = 0
        self.moving_positions[i, :m] = world.moving_positions
        self.moving_dirs[i, :m] = world.moving_dirs
        self._attach(i, world)

    def _attach(self, i: int, world: World) -> None:
        """Make ``world``'s arrays the views of row ``i``."""
        for name in _STACKED:
            setattr(world, name, getattr(self, name)[i])
        world._target_count = self.target_count[i]
        m = self.moving_counts[i]
        world.moving_positions = self.moving_positions[i, :m]
        world.moving_dirs = self.moving_dirs[i, :m]

    def __setstate__(self, state: dict) -> None:
        # A copy (copy.deepcopy, pickle) copies the views as standalone arrays: view them again.
        self.__dict__.update(state)
        for i, world in enumerate(self.worlds):
            if world is not None:
                self._attach(i, world)

    def step(self, directions: np.ndarray, stepping: np.ndarray) -> None:
        """``World.step(directions[i])`` for every world ``i`` where ``stepping[i]``, in order.

        Args:
            directions: ``int64 (W, N)`` moves as ``World.step`` takes them.
            stepping: ``bool (W,)`` the worlds to step.

        The outcome is in ``collision``, ``moved`` and ``step_reached`` (``(W, N)``, zero for
        worlds not stepped); each stepped world's ``t`` and ``reached`` advance as its ``step``
        would advance them.
        """
        w, n = self.num_worlds, self.num_robots
        directions = np.ascontiguousarray(directions, dtype=np.int64)
        stepping = np.asarray(stepping, dtype=np.bool_)
        # The compiled loop does not check bounds: wrong shapes must stop here.
        if directions.shape != (w, n) or stepping.shape != (w,):
            raise ValueError(
                f"directions must be ({w}, {n}) and stepping ({w},) for a stack of {w} worlds "
                f"of {n} robots, got {directions.shape} and {stepping.shape}"
            )
        chosen = np.flatnonzero(stepping).tolist()
        unbound = [i for i in chosen if self.worlds[i] is None]
        if unbound:
            raise ValueError(f"world {unbound[0]} is not bound: bind(i, world) before stepping it")
        random_walk = self.random_walk
        for i in chosen:
            world = self.worlds[i]
            m = self.moving_counts[i]
            if random_walk and m:
                # The draws World.step would take, from each world's generator in world order.
                self.draws[i, :m] = world.rng.random(m)
            world.t += 1
        self.collision[...] = 0
        self.moved[...] = False
        self.step_reached[...] = False
        _step_worlds(
            stepping,
            self.obstacles,
            self.robot_grid,
            self.moving_grid,
            self.target_count,
            self.positions,
            self.goals,
            self.headings,
            self.live,
            self.on_grid,
            self.steps,
            directions,
            self.moving_positions,
            self.moving_dirs,
            self.moving_counts,
            self.draws,
            random_walk,
            self.remove_on_goal,
            self.next_goal,
            self.classical,
            self.terminate_on_collision,
            self.reached,
            self.arrival_t,
            self.collision,
            self.moved,
            self.step_reached,
        )
        self.reached |= self.step_reached
        # Arrival counts and next goals, world by world (as World.step does after its kernel).
        for i in np.flatnonzero(self.step_reached.any(axis=1)).tolist():
            self.worlds[i]._after_arrivals(self.step_reached[i])


@numba.njit(cache=True, nogil=True)
def _step_worlds(
    stepping,
    obstacles,
    robot_grid,
    moving_grid,
    target_count,
    positions,
    goals,
    headings,
    live,
    on_grid,
    steps,
    directions,
    moving_positions,
    moving_dirs,
    moving_counts,
    draws,
    random_walk,
    remove_on_goal,
    next_goal,
    classical,
    terminate_on_collision,
    at_goal,
    arrival_t,
    collision,
    moved,
    reached,
):
    for w in range(stepping.shape[0]):
        if not stepping[w]:
            continue
        m = moving_counts[w]
        _step_kernel(
            obstacles[w],
            robot_grid[w],
            moving_grid[w],
            target_count[w],
            positions[w],
            goals[w],
            headings[w],
            live[w],
            on_grid[w],
            steps[w],
            directions[w],
            moving_positions[w, :m],
            moving_dirs[w, :m],
            draws[w, :m],
            random_walk,
            remove_on_goal,
            next_goal,
            classical,
            terminate_on_collision,
            at_goal[w],
            arrival_t[w],
            collision[w],
            moved[w],
            reached[w],
        )
