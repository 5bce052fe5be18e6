"""Prioritized planning: the compiled space-time A* against the pure-Python search it replaced.

One joint plan (``prioritized_plan``, as the ``prioritized`` method makes at reset, with the
reference experiment's settings: BFS-distance heuristics, 20 000 expansions per robot, the env's
``max_steps`` as horizon) per instance of three hard ids, the instances of the reference
experiment's first map seeds. Both searches must give the same plans, expansion counts and
expanded cells (the script stops if not). Reported: the median time per plan over the instances
(one run each), and expansions per second of the compiled search. One core.

The Python search is the oracle kept in ``tests/baselines/prioritized_python.py``.

Usage:
    python benchmarks/prioritized_planning.py [--maps 4]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from mrpp_bench.baselines.prioritized import prioritized_plan
from mrpp_bench.envs.registration import make_env

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.baselines import prioritized_python  # the oracle, beside the package

IDS = ["mrpp/Maze-31x31-128r-v0", "mrpp/DenseMAPF-32x32-160r-v0", "mrpp/Warehouse-48x64-256r-v0"]
BASE_SEED = 3_000_000


def _instance(env_id: str, map_seed: int):
    env = make_env(env_id)
    _, infos = env.reset(seed=map_seed, options={"map_seed": map_seed})
    state = env.state()
    starts = np.array([infos[a]["cell"] for a in env.agents], dtype=np.int64)
    goals = np.array([infos[a]["goal"] for a in env.agents], dtype=np.int64)
    config = env.unwrapped.config
    return state[0] > 0, starts, goals, config.on_goal != "stay", config.max_steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=4)
    args = parser.parse_args()
    print(
        "| id | instances | Python (s / plan) | compiled (s / plan) | speed-up | expansions / s |"
    )
    print("|---|---|---|---|---|---|")
    for env_id in IDS:
        python_s, compiled_s, rates = [], [], []
        for k in range(args.maps):
            obstacles, starts, goals, remove, horizon = _instance(env_id, BASE_SEED + k)
            settings = dict(
                remove_on_goal=remove,
                horizon=horizon,
                heuristic="distance",
                max_expansions=20_000,
            )
            prioritized_plan(obstacles, starts[:1], goals[:1], **settings)  # compiled already
            began = time.perf_counter()
            ours = prioritized_plan(obstacles, starts, goals, **settings)
            compiled_s.append(time.perf_counter() - began)
            with prioritized_python.python_search():
                began = time.perf_counter()
                theirs = prioritized_plan(obstacles, starts, goals, **settings)
                python_s.append(time.perf_counter() - began)
            for mine, old in zip(ours.plans, theirs.plans, strict=True):
                same = (
                    np.array_equal(mine.path, old.path)
                    and mine.expansions == old.expansions
                    and np.array_equal(mine.expanded.reshape(-1, 2), old.expanded.reshape(-1, 2))
                )
                if not same:
                    sys.exit(f"{env_id} map seed {BASE_SEED + k}: the two searches differ")
            rates.append(sum(p.expansions for p in ours.plans) / compiled_s[-1])
        slow, fast = statistics.median(python_s), statistics.median(compiled_s)
        print(
            f"| {env_id.removeprefix('mrpp/')} | {args.maps} | {slow:.2f} | {fast:.3f} | "
            f"{slow / fast:.0f}x | {statistics.median(rates) / 1e6:.1f} M |"
        )


if __name__ == "__main__":
    main()
