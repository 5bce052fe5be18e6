"""The compiled LaCAM (and LaCAM*) against pymapf's pure-Python LaCAM and PIBT, and against CBS's
optimum. LaCAM* (``refine=True``) spends its default 20 000 search steps refining its plan.

For each id and seed the instance is the env's reset (starts, goals, static map, its
``on_goal``). Every plan is checked (no vertex or swap conflict among the robots still on the
grid, one cell a step) and costed the env's way: a robot's cost is its first arrival (the env
ends its episode there). Rows: solved, sum of costs over the lower bound, solver seconds.

    python benchmarks/mapf_solvers.py                 # hard ids, 4 seeds, 10 s limit
    python benchmarks/mapf_solvers.py --seeds 2 --time-limit 5
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pymapf

import mrpp_bench
from mrpp_bench.baselines.lacam import first_arrival_cost, lacam

HARD = (
    "mrpp/Dense-32x32-160r-v0",
    "mrpp/Rooms-33x33-192r-v0",
    "mrpp/Warehouse-48x64-256r-v0",
    "mrpp/Maze-31x31-128r-v0",
    "mrpp/DenseMAPF-32x32-96r-v0",
)
SMALL = ("mrpp/Random-16x16-4r-v0", "mrpp/Random-32x32-16r-v0")


def instance(env_id: str, seed: int):
    env = mrpp_bench.make(env_id)
    _, infos = env.reset(seed=seed)
    starts = np.array([i["cell"] for i in infos.values()], dtype=np.int64)
    goals = np.array([i["goal"] for i in infos.values()], dtype=np.int64)
    lower = sum(i["optimal_length"] for i in infos.values())
    return env.state()[0] > 0, starts, goals, lower, env.config.on_goal == "remove"


def check(paths: np.ndarray, goals: np.ndarray, remove: bool) -> bool:
    """No conflict among robots still on the grid (with ``remove``, a robot leaves at its first
    arrival), one cell at most a step, every robot on its goal at the end."""
    at = (paths == goals[None]).all(axis=2)
    arrived = np.maximum.accumulate(at, axis=0)
    if not at[-1].all() or (np.abs(np.diff(paths, axis=0)).sum(axis=2) > 1).any():
        return False
    for t in range(1, len(paths)):
        live = ~arrived[t - 1] if remove else np.ones(len(goals), dtype=bool)
        cells = [tuple(c) for c in paths[t, live].tolist()]
        if len(set(cells)) < len(cells):
            return False
        before = [tuple(c) for c in paths[t - 1, live].tolist()]
        moves = {(a, b) for a, b in zip(before, cells, strict=True) if a != b}
        if any((b, a) in moves for a, b in moves):
            return False
    return True


def ours(refine: bool, restarts: int = 1):
    def solve(obstacles, starts, goals, remove, limit):
        begin = time.perf_counter()
        plan = lacam(
            obstacles,
            starts,
            goals,
            remove_on_goal=remove,
            time_limit=limit,
            refine=refine,
            restarts=restarts,
        )
        return (plan.paths if plan.solved else None), time.perf_counter() - begin

    return solve


def theirs(algorithm: str):
    def solve(obstacles, starts, goals, remove, limit):
        grid = pymapf.GridMap(obstacles.astype(np.uint8).tolist())
        agents = [
            pymapf.Agent(f"r{k}", tuple(s), tuple(g))
            for k, (s, g) in enumerate(zip(starts.tolist(), goals.tolist(), strict=True))
        ]
        options = {"time_limit": limit}
        begin = time.perf_counter()
        solution = pymapf.solve(pymapf.MAPFProblem(grid, agents), algorithm, **options)
        elapsed = time.perf_counter() - begin
        if solution is None:
            return None, elapsed
        horizon = max(len(p) for p in solution.paths.values())
        paths = np.array(
            [[*p, *[p[-1]] * (horizon - len(p))] for p in solution.paths.values()]
        ).transpose(1, 0, 2)
        return paths, elapsed

    return solve


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--time-limit", type=float, default=10.0)
    parser.add_argument("--restarts", type=int, default=32, help="for the lacam@restarts rows")
    parser.add_argument("--skip-star", action="store_true", help="leave LaCAM* out (10 s each)")
    args = parser.parse_args()
    lacam(np.zeros((3, 3), bool), np.array([[0, 0]]), np.array([[2, 2]]), True)  # compile
    restarted = f"lacam@restarts={args.restarts} (ours)"
    solvers = {
        "lacam (ours)": ours(refine=False),
        restarted: ours(refine=False, restarts=args.restarts),
        "lacam_star (ours)": ours(refine=True),
        "pymapf lacam": theirs("lacam"),
        "pymapf pibt": theirs("pibt"),
    }
    if args.skip_star:
        del solvers["lacam_star (ours)"]
    costs: dict[tuple[str, str, int], int | None] = {}
    print("| id | solver | solved | SoC / LB (solved) | seconds (median, max) |")
    print("|---|---|---|---|---|")
    for env_id, names in [(i, list(solvers)) for i in HARD] + [
        (i, [k for k in solvers if k.startswith("lacam")] + ["cbs"]) for i in SMALL
    ]:
        for name in names:
            solve = solvers.get(name) or theirs("cbs")
            solved, ratios, seconds = 0, [], []
            for seed in range(args.seeds):
                obstacles, starts, goals, lower, remove = instance(env_id, seed)
                paths, elapsed = solve(obstacles, starts, goals, remove, args.time_limit)
                seconds.append(elapsed)
                costs[env_id, name, seed] = None
                if paths is None:
                    continue
                if name != "cbs" and name.startswith("lacam") and not check(paths, goals, remove):
                    raise AssertionError(f"{name} returned an invalid plan on {env_id} {seed}")
                solved += 1
                costs[env_id, name, seed] = first_arrival_cost(paths, goals)
                ratios.append(costs[env_id, name, seed] / lower)
            ratio = f"{statistics.mean(ratios):.3f}" if ratios else "-"
            print(
                f"| `{env_id}` | {name} | {solved}/{args.seeds} | {ratio} | "
                f"{statistics.median(seconds):.2f}, {max(seconds):.2f} |",
                flush=True,
            )
    # Issue 19's bar for a compiled LaCAM: every instance pymapf's LaCAM solves, solved at no
    # higher sum of costs (first arrivals: the env's cost).
    print("\n| id | ours | pymapf lacam solves | ours solves, SoC no higher |")
    print("|---|---|---|---|")
    for env_id in HARD:
        for name in (k for k in solvers if k.startswith("lacam") and "lacam_star" not in k):
            theirs_solved = [
                s for s in range(args.seeds) if costs[env_id, "pymapf lacam", s] is not None
            ]
            ok = sum(
                1
                for s in theirs_solved
                if costs[env_id, name, s] is not None
                and costs[env_id, name, s] <= costs[env_id, "pymapf lacam", s]
            )
            print(f"| `{env_id}` | {name} | {len(theirs_solved)} | {ok} |", flush=True)


if __name__ == "__main__":
    main()
