"""LaCAM (Okumura, AAAI 2023) over mrpp-bench's rules, with the compiled PIBT as its
configuration generator.

LaCAM searches the graph of joint configurations (one cell per robot) depth first. A node's
successors are generated lazily: each node keeps a queue of constraints ("robot i goes to cell
v", growing one robot at a time in the node's priority order), and each visit pops one
constraint and asks PIBT for a configuration that meets it. The first visit uses no constraint,
so in easy instances LaCAM follows PIBT; where PIBT loops, the constraints eventually enumerate
every successor, which makes the search complete (a configuration is the whole state, under
``remove`` and ``stay`` alike: a search that runs out of configurations proves there is no plan).

Finished robots follow the env's ``on_goal``: with ``remove`` a robot that reaches its goal
leaves (its cell frees), with ``stay`` it stays there as an obstacle for good; either way it never
moves again. Plans are therefore executable as they are under the env's rules, where a classical
MAPF plan may pass a robot over its own goal before it settles there (the env ends a robot's
episode on its first arrival). Under ``stay`` the order of arrivals matters. Two rules keep the
search off configurations that lead nowhere (neither removes a configuration a plan can go
through): a robot does not step onto its goal while its arrival would cut another robot off its
own goal (``_walling_goals``, passed to PIBT as the cell that robot avoids), and a configuration
in which the robots left on their goals cut a robot off is dropped (``_cut_off``). And PIBT
steers by distances around the parked robots (``_ParkedDistances``, one table per set of them),
not through them. On the reference's MAPF ids these three take LaCAM's success at the smallest
robot count from 3-41% to 88-100% (``experiments/results/reference/``). ``restarts`` runs more
searches with other tie-breaking in the same budget and keeps the cheapest plan (LaCAM3's
restarts).

This is LaCAM, not LaCAM*: the first solution is returned, it is not refined towards the
optimum. With ``refine=True`` it is LaCAM* (Okumura, IJCAI 2023): the
search goes on after the first plan, every configuration met again adds an edge and improves the
costs through it (a Dijkstra pass from the node that met it), nodes that cannot beat the best
plan (cost so far plus the sum of the unfinished robots' distances) are dropped, and the best
plan is returned when the budget ends; when the search runs out of nodes first, that plan is
optimal under the env's rules (sum of first-arrival times) and ``MAPFPlan.optimal`` says so.

The search is bounded by ``max_iterations`` search steps (deterministic) and ``time_limit`` (wall
clock, a safety net): results are reproducible whenever the step budget ends the search first.
"""

from __future__ import annotations

import heapq
import time
from collections import deque
from dataclasses import dataclass

import numba
import numpy as np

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


@dataclass(frozen=True)
class MAPFPlan:
    """A joint plan: ``paths[i][t]`` is robot ``i``'s cell ``(row, col)`` at time ``t``.

    Attributes:
        paths: ``int64 (T+1, N, 2)`` cells by time; empty (``T+1 == 0``) when none was found.
        solved: Whether every robot reaches its goal.
        nodes: Configurations generated.
        runtime_s: Wall time of the search.
        reason: Why no plan was found ("" when solved).
        optimal: The plan is proven optimal (LaCAM* that exhausted its search).
    """

    paths: np.ndarray
    solved: bool
    nodes: int
    runtime_s: float
    reason: str = ""
    optimal: bool = False


class _Node:
    __slots__ = (
        "config",
        "cost",
        "depth",
        "h",
        "neighbours",
        "order",
        "parent",
        "priorities",
        "tree",
    )

    def __init__(self, config, parent, priorities, order, depth):
        self.config = config
        self.parent = parent
        self.priorities = priorities
        self.order = order  # moving robots, highest priority first
        self.tree: deque = deque([((), ())])
        self.depth = depth
        # LaCAM* only: cost from the start, lower bound to the goal, known successors.
        self.cost = 0
        self.h = 0
        self.neighbours: list[_Node] = []


def lacam(
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    remove_on_goal: bool,
    max_iterations: int = 200_000,
    time_limit: float = 30.0,
    seed: int | list[int] = 0,
    refine: bool = False,
    restarts: int = 1,
) -> MAPFPlan:
    """Solve one instance with LaCAM (or LaCAM*, ``refine``) under the env's rules.

    Args:
        obstacles: ``bool (H, W)`` static obstacles.
        starts, goals: ``int64 (N, 2)`` cells; starts distinct, goals distinct.
        remove_on_goal: The env's ``on_goal == "remove"`` (else ``stay``).
        max_iterations: Search steps before giving up: each step pops one node's next constraint
            and asks PIBT for a successor (one PIBT call), whether or not that successor is
            new. Deterministic, unlike ``time_limit``.
        time_limit: Seconds before giving up.
        seed: Tie-breaking between cells at equal distance and the order of constraints (what
            ``numpy.random.default_rng`` takes: an int or a list of them).
        refine: LaCAM*: go on after the first plan until the budget ends or no node can beat
            the best plan (then ``optimal``); it meets LaCAM's plan first, at no higher cost.
        restarts: Searches to run, each with its own tie-breaking and constraint order (the
            first with ``seed``, search ``k`` with ``[seed, k]``), in the one budget: a search
            after the first runs only while ``max_iterations`` and ``time_limit`` have some
            left, and the cheapest plan (sum of first-arrival times) is kept, the earliest on a
            tie (LaCAM3's restarts). 1 (the default) is LaCAM itself.

    Returns:
        The plan; ``solved`` False (and empty paths) if the budget ran out or the search space
        was exhausted before any plan was found. ``nodes`` and ``runtime_s`` cover every search.
    """
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 1:
        raise ValueError(f"restarts={restarts!r}: give a whole number of searches, 1 or more")
    begin = time.perf_counter()
    instance = _Instance(obstacles, starts, goals, remove_on_goal)  # shared by the searches
    best: MAPFPlan | None = None
    best_cost = 0
    nodes, steps_left = 0, max_iterations
    first: MAPFPlan | None = None
    for k in range(restarts):
        time_left = time_limit - (time.perf_counter() - begin)
        if k > 0 and (steps_left <= 0 or time_left <= 0):
            break
        plan, steps, exhausted = _search(
            instance, steps_left, time_left, seed if k == 0 else [seed, k], refine
        )
        first = first or plan
        nodes += plan.nodes
        steps_left -= steps
        if plan.solved:
            cost = first_arrival_cost(plan.paths, goals)
            if best is None or cost < best_cost:
                best, best_cost = plan, cost
        if exhausted:
            break  # the whole space searched: nothing cheaper, or nothing at all, to find
    chosen = best or first
    return MAPFPlan(
        chosen.paths,
        chosen.solved,
        nodes,
        time.perf_counter() - begin,
        chosen.reason,
        chosen.optimal,
    )


def first_arrival_cost(paths: np.ndarray, goals: np.ndarray) -> int:
    """Sum over robots of the first time each is on its goal in ``paths`` (``(T+1, N, 2)``)."""
    at = (paths == np.asarray(goals)[None]).all(axis=2)
    return int(np.argmax(at, axis=0).sum())


class _Instance:
    """What every search of one instance shares: its tables (neighbours, distances, the parked
    robots' distance cache) and work arrays, made once however many searches run."""

    def __init__(
        self, obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray, remove_on_goal: bool
    ) -> None:
        height, width = obstacles.shape
        self.obstacles = obstacles
        self.width = width
        self.cells = height * width
        self.nbr = neighbour_table(obstacles)
        self.dist = distance_tables(obstacles, goals)
        self.start = (starts[:, 0] * width + starts[:, 1]).astype(np.int64)
        self.goal = (goals[:, 0] * width + goals[:, 1]).astype(np.int64)
        self.scratch = _Scratch(self.cells)
        self.parked = None if remove_on_goal else _ParkedDistances(obstacles, self.goal, self.dist)


def _search(
    instance: _Instance,
    max_iterations: int,
    time_limit: float,
    seed: int | list[int],
    refine: bool,
) -> tuple[MAPFPlan, int, bool]:
    """One LaCAM (or LaCAM*) search: its plan, the search steps it took, and whether it ran out
    of configurations (then no cheaper plan, or no plan at all, exists)."""
    begin = time.perf_counter()
    width, cells, nbr, dist = instance.width, instance.cells, instance.nbr, instance.dist
    start, goal = instance.start, instance.goal
    n = len(start)
    rng = np.random.default_rng(seed)
    tie = rng.random(cells)

    def make_node(config, parent, priorities, depth) -> _Node:
        moving = np.flatnonzero(config != goal)
        order = moving[step_order(priorities[moving])]
        return _Node(config, parent, priorities, order, depth)

    robots = np.arange(n)
    root = make_node(start, None, initial_priorities(dist[robots, start]), 0)
    root.h = int(dist[robots, start].sum())
    explored = {start.tobytes(): root}
    stack = [root]
    best: _Node | None = None  # LaCAM*'s best goal node so far
    generated = 1
    steps = 0
    while stack:
        steps += 1
        if steps > max_iterations or time.perf_counter() - begin > time_limit:
            if best is not None:
                return _plan(best, width, generated, begin), steps - 1, False
            limit = (
                f"max_iterations={max_iterations}"
                if steps > max_iterations
                else f"time_limit={time_limit:g} s"
            )
            return _failed(n, generated, begin, f"no plan within {limit}"), steps - 1, False
        node = stack[-1]
        if len(node.order) == 0:
            if not refine:
                return _plan(node, width, generated, begin), steps, False
            best = best or node  # LaCAM's plan; from here on, only cheaper ones
        if best is not None and node.cost + node.h >= best.cost:
            stack.pop()  # cannot lead to a cheaper plan (the goal node itself included)
            continue
        if not node.tree:
            stack.pop()
            continue
        who, where = _next_constraint(node, nbr, rng)
        successor = _successor(node, who, where, instance, tie)
        if successor is None:
            continue
        key = successor.tobytes()
        known = explored.get(key)
        if known is not None:
            if refine:
                if known not in node.neighbours:
                    # A new edge (through the known ones costs are as low as they go already).
                    node.neighbours.append(known)
                    _rewire(node, stack, best)
            elif known.depth > node.depth + 1:  # reached sooner this way: a shorter prefix
                known.parent, known.depth = node, node.depth + 1
            stack.append(known)  # revisit: its remaining constraints lead elsewhere
            continue
        at_goal = successor == goal
        child = make_node(
            successor, node, update_priorities(node.priorities, at_goal), node.depth + 1
        )
        if refine:
            # A step costs one per robot not yet finished (the sum of first-arrival times);
            # the bound: each unfinished robot needs at least its distance in moves.
            child.cost = node.cost + len(node.order)
            child.h = int(dist[robots, successor].sum())
            node.neighbours.append(child)
        explored[key] = child
        stack.append(child)
        generated += 1
    if best is None:
        reason = "the search space is exhausted: no plan exists"
        return _failed(n, generated, begin, reason), steps, True
    plan = _plan(best, width, generated, begin)
    return MAPFPlan(plan.paths, True, plan.nodes, plan.runtime_s, optimal=True), steps, True


def _next_constraint(node: _Node, nbr: np.ndarray, rng: np.random.Generator) -> tuple:
    """Pop the node's next constraint and queue its children (one more robot constrained,
    to each of its cells in a random order)."""
    who, where = node.tree.popleft()
    depth = len(who)
    if depth < len(node.order):
        i = int(node.order[depth])
        here = int(node.config[i])
        options = [here] + [int(u) for u in nbr[here] if u >= 0]
        for k in rng.permutation(len(options)).tolist():
            node.tree.append(((*who, i), (*where, options[k])))
    return who, where


def _rewire(source: _Node, stack: list[_Node], best: _Node | None) -> None:
    """Lower the costs reachable through ``source``'s edges (Dijkstra from it; a step from a
    node costs one per unfinished robot there). A node made cheaper goes back on the stack
    when it may now lead to a plan cheaper than ``best`` (it may have been dropped as one that
    could not, with constraints left to try)."""
    heap = [(source.cost, id(source), source)]
    while heap:
        cost, _, node = heapq.heappop(heap)
        if cost > node.cost:
            continue
        step = len(node.order)
        for nxt in node.neighbours:
            if node.cost + step < nxt.cost:
                nxt.cost = node.cost + step
                nxt.parent = node
                heapq.heappush(heap, (nxt.cost, id(nxt), nxt))
                if best is not None and nxt.cost + nxt.h < best.cost:
                    stack.append(nxt)


class _ParkedDistances:
    """Distance tables around the robots left on their goals (``on_goal="stay"``), one per set
    of such robots, the most recent ``keep`` kept: PIBT then steers the others around the
    robots that wall their way, not into them."""

    def __init__(self, obstacles: np.ndarray, goal: np.ndarray, static: np.ndarray, keep=16):
        self.obstacles = obstacles.ravel()
        self.goal = goal
        self.static = static
        self.keep = keep
        self.tables: dict[bytes, np.ndarray] = {}
        self.width = obstacles.shape[1]
        self.shape = obstacles.shape

    def get(self, finished: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """The table for robots ``moving`` with robots ``finished`` parked on their goals."""
        if finished.size == 0:
            return self.static
        key = finished.tobytes()
        table = self.tables.pop(key, None)
        if table is None:
            walls = self.obstacles.copy()
            walls[self.goal[finished]] = True
            table = self.static.copy()
            nbr = neighbour_table(walls.reshape(self.shape))
            distance_rows(nbr, self.goal[moving], moving, table)
            if len(self.tables) >= self.keep:
                self.tables.pop(next(iter(self.tables)))
        self.tables[key] = table  # most recent last
        return table


class _Scratch:
    """Per-search work arrays (cells long), filled with -1 between uses where said."""

    def __init__(self, cells: int) -> None:
        self.occ_now = np.full(cells, -1, dtype=np.int64)  # -1 between uses
        self.occ_nxt = np.full(cells, -1, dtype=np.int64)  # -1 between uses
        self.label = np.empty(cells, dtype=np.int64)
        self.queue = np.empty(cells, dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def _components(nbr, blocked, label, queue):  # pragma: no cover (compiled)
    """Label the 4-connected components of the cells not ``blocked`` (-1 on blocked ones)."""
    label[:] = -1
    count = 0
    for first in range(nbr.shape[0]):
        if blocked[first] or label[first] >= 0:
            continue
        label[first] = count
        queue[0] = first
        head, tail = 0, 1
        while head < tail:
            u = queue[head]
            head += 1
            for a in range(4):
                v = nbr[u, a]
                if v >= 0 and not blocked[v] and label[v] < 0:
                    label[v] = count
                    queue[tail] = v
                    tail += 1
        count += 1


@numba.njit(cache=True, nogil=True)
def _cut_off(nbr, blocked, cells, goals, label, queue):  # pragma: no cover (compiled)
    """True if some robot at ``cells[k]`` cannot reach ``goals[k]`` around ``blocked``."""
    _components(nbr, blocked, label, queue)
    for k in range(cells.shape[0]):  # noqa: SIM110 (a loop: numba compiles no generators)
        if label[cells[k]] != label[goals[k]]:
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _walling_goals(nbr, blocked, cells, goals, label, queue):  # pragma: no cover (compiled)
    """``avoid`` for ``pibt_step``: the goal of each robot next to it whose arrival there
    would cut another robot off its own goal for good (``on_goal="stay"``), else -1."""
    m = cells.shape[0]
    avoid = np.full(m, -1, dtype=np.int64)
    for k in range(m):
        g = goals[k]
        near = False
        for a in range(4):
            if nbr[cells[k], a] == g:
                near = True
        if not near:
            continue
        blocked[g] = True
        _components(nbr, blocked, label, queue)
        blocked[g] = False
        for j in range(m):
            # A robot on the goal itself moves off it first: not counted.
            if j != k and cells[j] != g and label[cells[j]] != label[goals[j]]:
                avoid[k] = g
                break
    return avoid


def _successor(
    node: _Node, who: tuple, where: tuple, instance: _Instance, tie: np.ndarray
) -> np.ndarray | None:
    """PIBT's configuration after ``node`` meeting the constraints, or None (no such
    configuration, or, with ``on_goal="stay"``, one where a robot left on its goal cuts another
    off its own: such a configuration leads to no plan)."""
    goal, dist, nbr, parked = instance.goal, instance.dist, instance.nbr, instance.parked
    scratch = instance.scratch
    moving = node.order  # robots not yet on their goals, by priority
    config = node.config
    blocked = instance.obstacles.ravel().copy()
    avoid = NO_AVOID
    remove_on_goal = parked is None
    if not remove_on_goal:
        finished = np.flatnonzero(config == goal)
        blocked[config[finished]] = True
        dist = parked.get(finished, moving)
        avoid = _walling_goals(
            nbr, blocked, config[moving], goal[moving], scratch.label, scratch.queue
        )
    # PIBT works on the moving robots only: index k of the arrays below is robot moving[k].
    local = {int(robot): k for k, robot in enumerate(moving.tolist())}
    forced_who = np.array([local[i] for i in who], dtype=np.int64)
    forced_where = np.array(where, dtype=np.int64)
    nxt = pibt_step(
        config[moving],
        np.arange(len(moving), dtype=np.int64),
        moving,
        dist,
        nbr,
        blocked,
        tie,
        forced_who,
        forced_where,
        scratch.occ_now,
        scratch.occ_nxt,
        avoid,
    )
    if nxt.size == 0:
        return None
    if not remove_on_goal:
        arriving = nxt == goal[moving]
        if arriving.any():  # robots that arrive now may, together, wall others in
            still = ~arriving
            blocked[nxt[arriving]] = True
            if _cut_off(
                nbr, blocked, nxt[still], goal[moving][still], scratch.label, scratch.queue
            ):
                return None
    successor = config.copy()
    successor[moving] = nxt
    return successor


def _plan(node: _Node, width: int, generated: int, begin: float) -> MAPFPlan:
    configs = []
    while node is not None:
        configs.append(node.config)
        node = node.parent
    flat = np.stack(configs[::-1])
    paths = np.stack(np.divmod(flat, width), axis=2).astype(np.int64)
    return MAPFPlan(paths, True, generated, time.perf_counter() - begin)


def _failed(n: int, generated: int, begin: float, reason: str) -> MAPFPlan:
    empty = np.zeros((0, n, 2), dtype=np.int64)
    return MAPFPlan(empty, False, generated, time.perf_counter() - begin, reason)
