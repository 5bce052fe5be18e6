"""Planner speed: our compiled A* against pyastar2d (C++) and a plain-Python heapq A*, and D* Lite
repair against A* from scratch.

Maps: random cell density (32x32 d=0.2, 64x64 d=0.3, 256x256 d=0.3), start a random free cell of
the bottom-left quarter, goal the top-right corner; maps without a path are redrawn. Every solver
must return the same optimal length on every map (the script stops if one does not). Time per
plan is the median over maps of the best of 5 repeats; expansions per second use our A*'s own
count. pyastar2d reports no expansions.

D* Lite repair: on each map, block one cell of the current path whose removal leaves the shortest
length unchanged, then compare the expansions of the D* Lite repair with A* from scratch.

Usage:
    pip install pyastar2d   # the C++ reference (optional: skipped if missing)
    python benchmarks/planners.py [--maps 30]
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=30, help="maps per size (default 30)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    # Compile (or load from numba's cache) before timing.
    astar(np.zeros((4, 4), dtype=bool), (3, 0), (0, 3))
    DStarLite(np.zeros((4, 4), dtype=bool), (3, 0), (0, 3)).plan()

    print(
        f"{'map':<14}{'ours ms':>9}{'pyastar2d ms':>14}{'python ms':>11}{'ours/pyastar2d':>16}"
        f"{'expansions/s':>14}{'D* repair':>11}{'A* scratch':>12}{'ratio':>8}"
    )
    for size, density in CASES:
        ours, theirs, plain, rates, repairs = [], [], [], [], []
        for _ in range(args.maps):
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
            pair = dstar_repair(obstacles, start, goal, rng)
            if pair is not None:
                repairs.append(pair)
        ms = statistics.median(ours) * 1e3
        ref = statistics.median(theirs) * 1e3 if theirs else float("nan")
        repair = statistics.median([r for r, _ in repairs]) if repairs else float("nan")
        scratch = statistics.median([s for _, s in repairs]) if repairs else float("nan")
        print(
            f"{f'{size}x{size} d={density}':<14}{ms:>9.3f}{ref:>14.3f}"
            f"{statistics.median(plain) * 1e3:>11.3f}{ms / ref:>15.2f}x"
            f"{statistics.median(rates):>14.3g}{repair:>11.0f}{scratch:>12.0f}"
            f"{scratch / max(repair, 1):>7.0f}x"
        )


if __name__ == "__main__":
    main()
