"""Lifelong speed: time per step of the env and of a lifelong method, on one core.

The issue's goal: with 256 robots on the 64x64 lifelong warehouse, a step of the env plus online
PIBT under 5 ms on one core. Each row plays whole seeded episodes of a registered lifelong id
through the PettingZoo env (``env.step`` with the method's actions, nothing else: no metrics
trace) and reports the median and mean milliseconds per step of ``env.step`` and of
``policy.act`` (and the 95th percentile of ``act``), with the episode's throughput (goals per
step). Numba's threads are pinned to 1
and the first episode of each method warms the compiled kernels and is not timed.

    python benchmarks/lifelong.py                               # pibt, 256 robots, 3 episodes
    python benchmarks/lifelong.py --methods pibt windowed astar --episodes 1
    python benchmarks/lifelong.py --env mrpp/LifelongWarehouse-64x64-128r-v0
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # one core, before numba is imported
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import statistics
import time

import mrpp_bench
from mrpp_bench.baselines.policies import make_policy


def play(env_id: str, method: str, seed: int) -> tuple[list[float], list[float], float]:
    """Per-step ``env.step`` and ``act`` seconds of one episode, and its throughput."""
    env = mrpp_bench.make(env_id)
    policy = make_policy(method)
    observations, infos = env.reset(seed=seed)
    policy.reset(env, observations, infos, seed=seed)
    step_s, act_s = [], []
    while env.agents:
        begin = time.perf_counter()
        actions = policy.act(observations, infos)
        middle = time.perf_counter()
        observations, _, _, _, step_infos = env.step(actions)
        end = time.perf_counter()
        infos = {**infos, **step_infos}
        act_s.append(middle - begin)
        step_s.append(end - middle)
    throughput = float(env.world.goals_reached.sum()) / env.world.t
    return step_s, act_s, throughput


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--env", default="mrpp/LifelongWarehouse-64x64-256r-v0")
    parser.add_argument("--methods", nargs="+", default=["pibt"])
    parser.add_argument("--episodes", type=int, default=3)
    args = parser.parse_args()
    print(f"{args.env}, {args.episodes} timed episodes per method, one core")
    print(
        f"{'method':<12}{'env.step ms':>12}{'act ms':>10}{'act p95':>10}{'sum ms':>10}"
        f"{'(mean sum)':>12}{'throughput':>12}"
    )
    for method in args.methods:
        play(args.env, method, seed=10_000)  # warm-up: compiled kernels, caches
        steps, acts, rates = [], [], []
        for seed in range(args.episodes):
            step_s, act_s, rate = play(args.env, method, seed)
            steps += step_s
            acts += act_s
            rates.append(rate)
        both = [a + b for a, b in zip(steps, acts, strict=True)]
        print(
            f"{method:<12}{1e3 * statistics.median(steps):>12.2f}"
            f"{1e3 * statistics.median(acts):>10.2f}"
            f"{1e3 * statistics.quantiles(acts, n=20)[-1]:>10.2f}"
            f"{1e3 * statistics.median(both):>10.2f}"
            f"{1e3 * statistics.mean(both):>12.2f}{statistics.mean(rates):>12.3f}"
        )


if __name__ == "__main__":
    main()
