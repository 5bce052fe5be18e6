"""Planner speed: our compiled A* against pyastar2d (C++) and a plain-Python heapq A*, D* Lite
repair against A* from scratch, and the D* Lite policy's cost per robot-step as robots are added.

Maps: random cell density (32x32 d=0.2, 64x64 d=0.3, 256x256 d=0.3), start a random free cell of
the bottom-left quarter, goal the top-right corner; maps without a path are redrawn. Every solver
must return the same optimal length on every map (the script stops if one does not). Time per
plan is the median over maps of the best of 5 repeats; expansions per second use our A*'s own
count. pyastar2d reports no expansions.

D* Lite repair, two cases, each against A* from scratch on the changed map:
- best case: block one cell of the current path whose removal leaves the shortest length
  unchanged (one repair per map);
- random changes: the robot walks its path for 20 steps; before each step 1-4 cells change, half
  of them a cell of the current path that becomes blocked, the rest a random cell that toggles.
Reported: median and mean expansions of both, and the share of repairs that cost more than A*.

D* Lite policy scaling: the ``dstar_lite`` policy on ``mrpp/Random-64x64-64r-v0`` with 16 to 128
robots, decision time per robot-step (wall time of ``act`` over the robot-steps it decided), for
the default (static and moving obstacles in each robot's map) and ``sense_robots=True`` (every
other robot in the map too, so every robot repairs its search at every step).

Usage:
    pip install pyastar2d   # the C++ reference (optional: skipped if missing)
    python benchmarks/planners.py [--maps 30] [--only astar|repair|scaling]
"""

from __future__ import annotations

import argparse
import heapq
import statistics
import time
from collections.abc import Callable

import numpy as np

from mrpp_bench.baselines import DStarLite, astar
from mrpp_bench.core.search import bfs_distances

CASES = [(32, 0.2), (64, 0.3), (256, 0.3)]
REPEATS = 5

try:
    import pyastar2d
except ImportError:  # optional reference
    pyastar2d = None


def python_astar(obstacles: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> int:
    """Plain-Python heapq A* (Manhattan, larger-g ties): the reference for "no compilation"."""
    height, width = obstacles.shape
    g = {start: 0}
    closed = set()
    gr, gc = goal
    heap = [(abs(start[0] - gr) + abs(start[1] - gc), 0, start)]
    while heap:
        _, neg_g, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        closed.add(cell)
        if cell == goal:
            return -neg_g
        r, c = cell
        ng = -neg_g + 1
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < height and 0 <= nc < width and not obstacles[nr, nc]:
                nxt = (nr, nc)
                if nxt not in closed and ng < g.get(nxt, 1 << 60):
                    g[nxt] = ng
                    heapq.heappush(heap, (ng + abs(nr - gr) + abs(nc - gc), -ng, nxt))
    return -1


def draw_case(rng: np.random.Generator, size: int, density: float):
    goal = (0, size - 1)
    while True:
        obstacles = rng.random((size, size)) < density
        obstacles[goal] = False
        dist = bfs_distances(obstacles, goal)
        quarter = np.zeros_like(obstacles)
        quarter[size // 2 :, : size // 2] = True
        candidates = np.argwhere(quarter & (dist > 0))
        if len(candidates):
            start = tuple(candidates[rng.integers(len(candidates))].tolist())
            return obstacles, start, goal, int(dist[start])


def best_time(fn: Callable[[], object]) -> float:
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def dstar_repair(obstacles, start, goal, rng) -> tuple[int, int] | None:
    """(D* Lite repair expansions, A* from-scratch expansions) after one harmless blocked cell."""
    planner = DStarLite(obstacles, start, goal)
    length = planner.plan()
    path = [tuple(p) for p in planner.path().tolist()][1:-1]
    rng.shuffle(path)
    for cell in path:
        blocked = obstacles.copy()
        blocked[cell] = True
        if astar(blocked, start, goal).cost != length:
            continue  # a real detour: not the case this figure is about
        before = planner.expansions
        planner.update_cells([(cell, True)])
        assert planner.plan() == length
        return planner.expansions - before, astar(blocked, start, goal).expansions
    return None


def random_change_repairs(obstacles, start, goal, rng, steps=20) -> list[tuple[int, int]]:
    """(D* Lite repair, A* from scratch) expansions while 1-4 cells change a step."""
    world = obstacles.copy()
    planner = DStarLite(world, start, goal)
    planner.plan()
    cell = start
    height, width = world.shape
    pairs = []
    for _ in range(steps):
        path = [tuple(p) for p in planner.path().tolist()]
        if len(path) < 2:
            break
        cell = path[1]
        planner.move_to(cell)
        if cell == goal:
            break
        changes = []
        on_path = [c for c in path[2:-1]]
        for k in range(int(rng.integers(1, 5))):
            if k % 2 == 0 and on_path:
                target = on_path[int(rng.integers(len(on_path)))]
                value = True
            else:
                target = (int(rng.integers(height)), int(rng.integers(width)))
                value = not world[target]
            if target in (cell, goal):
                continue
            world[target] = value
            changes.append((target, value))
        before = planner.expansions
        planner.update_cells(changes)
        cost = planner.plan()
        scratch = astar(world, cell, goal)
        if scratch.cost != cost:
            raise SystemExit(f"D* Lite cost {cost} != A* {scratch.cost} after random changes")
        if np.isfinite(cost):
            pairs.append((planner.expansions - before, scratch.expansions))
    return pairs


def repair_summary(pairs: list[tuple[int, int]]) -> str:
    repair = np.array([r for r, _ in pairs], dtype=float)
    scratch = np.array([s for _, s in pairs], dtype=float)
    return (
        f"{len(pairs):>7}{np.median(repair):>9.0f}{repair.mean():>9.1f}"
        f"{np.median(scratch):>9.0f}{scratch.mean():>9.1f}{scratch.mean() / repair.mean():>8.1f}x"
        f"{(repair > scratch).mean() * 100:>9.1f}%"
    )


def repair_benchmark(maps: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    print(
        f"{'map':<14}{'case':<16}{'repairs':>7}{'D* med':>9}{'D* mean':>9}{'A* med':>9}"
        f"{'A* mean':>9}{'ratio':>9}{'D* > A*':>10}"
    )
    for size, density in CASES[:2]:
        best, random_changes = [], []
        for _ in range(maps):
            obstacles, start, goal, _ = draw_case(rng, size, density)
            pair = dstar_repair(obstacles, start, goal, rng)
            if pair is not None:
                best.append(pair)
            random_changes.extend(random_change_repairs(obstacles, start, goal, rng))
        name = f"{size}x{size} d={density}"
        print(f"{name:<14}{'one blocked':<16}{repair_summary(best)}")
        print(f"{name:<14}{'1-4 changes':<16}{repair_summary(random_changes)}")


SCALING_VARIANTS = (("default", {}), ("sense_robots", {"sense_robots": True}))


def scaling_benchmark(
    robot_counts: tuple[int, ...], episodes: int, variants=SCALING_VARIANTS
) -> None:
    import mrpp_bench
    from mrpp_bench.baselines import make_policy
    from mrpp_bench.experiments.runner import run_episode

    run_episode(mrpp_bench.make("mrpp/Random-16x16-4r-v0"), make_policy("dstar_lite"), 0)
    print(f"{'robots':>6}  {'variant':<22}{'ms per robot-step':>19}{'replans per robot':>19}")
    for variant, kwargs in variants:
        for robots in robot_counts:
            env = mrpp_bench.make("mrpp/Random-64x64-64r-v0", num_robots=robots)
            policy = make_policy("dstar_lite", **kwargs)
            seconds = steps = replans = 0.0
            for episode in range(episodes):
                result = run_episode(env, policy, episode)
                seconds += sum(row.decision_ms for row in result.robots) / 1e3
                steps += sum(row.steps for row in result.robots)
                replans += sum(row.replans for row in result.robots)
            print(
                f"{robots:>6}  {variant:<22}{seconds / steps * 1e3:>19.4f}"
                f"{replans / (robots * episodes):>19.1f}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=30, help="maps per size (default 30)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", choices=("astar", "repair", "scaling"), default=None)
    parser.add_argument("--episodes", type=int, default=3, help="episodes per scaling point")
    args = parser.parse_args()
    # Compile (or load from numba's cache) before timing.
    astar(np.zeros((4, 4), dtype=bool), (3, 0), (0, 3))
    DStarLite(np.zeros((4, 4), dtype=bool), (3, 0), (0, 3)).plan()
    if args.only in (None, "astar"):
        astar_benchmark(args.maps, args.seed)
    if args.only in (None, "repair"):
        repair_benchmark(args.maps, args.seed)
    if args.only in (None, "scaling"):
        scaling_benchmark((16, 32, 64, 128), args.episodes)


def astar_benchmark(maps: int, seed: int) -> None:
    rng = np.random.default_rng(seed)

    print(
        f"{'map':<14}{'ours ms':>9}{'pyastar2d ms':>14}{'python ms':>11}{'ours/pyastar2d':>16}"
        f"{'expansions/s':>14}"
    )
    for size, density in CASES:
        ours, theirs, plain, rates = [], [], [], []
        for _ in range(maps):
            obstacles, start, goal, length = draw_case(rng, size, density)
            result = astar(obstacles, start, goal)
            if result.cost != length or python_astar(obstacles, start, goal) != length:
                raise SystemExit(f"length mismatch on a {size}x{size} map")
            t = best_time(lambda o=obstacles, s=start, g=goal: astar(o, s, g))
            ours.append(t)
            rates.append(result.expansions / t)
            plain.append(best_time(lambda o=obstacles, s=start, g=goal: python_astar(o, s, g)))
            if pyastar2d is not None:
                weights = np.where(obstacles, np.inf, 1.0).astype(np.float32)
                path = pyastar2d.astar_path(weights, start, goal, allow_diagonal=False)
                if len(path) - 1 != length:
                    raise SystemExit(f"pyastar2d length mismatch on a {size}x{size} map")
                theirs.append(
                    best_time(
                        lambda w=weights, s=start, g=goal: pyastar2d.astar_path(
                            w, s, g, allow_diagonal=False
                        )
                    )
                )
        ms = statistics.median(ours) * 1e3
        ref = statistics.median(theirs) * 1e3 if theirs else float("nan")
        print(
            f"{f'{size}x{size} d={density}':<14}{ms:>9.3f}{ref:>14.3f}"
            f"{statistics.median(plain) * 1e3:>11.3f}{ms / ref:>15.2f}x"
            f"{statistics.median(rates):>14.3g}"
        )


if __name__ == "__main__":
    main()
