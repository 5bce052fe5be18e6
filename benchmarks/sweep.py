"""Sweep speed: episodes per second per core for each method on the Paper presets, the full
static protocol extrapolated, and the speed-up with workers (process pool and local Ray).

1. Per method, one chunk of ``--episodes`` (map, run) episodes played in this process
   (``run_chunk``, what a sweep's worker does) after a warm-up chunk (numba compiled, the
   checkpoint loaded): episodes/s on one core, and for the DQN the arithmetic of its cost:
   robot-decisions per episode x time per robot-decision (its batched forward passes). Each
   method twice: in the worlds of one ``StackedEnvs`` (``stacked``, what sweeps and ``eval``
   do) and through each episode's PettingZoo env (``pettingzoo``: the DQN 64 episodes in
   lockstep, a planner one episode at a time).
2. The full static protocol (A* and a DQN on mrpp/PaperStatic-v0, 5000 maps x 100 runs):
   500 000 episodes per method at those rates on 2 cores, for each static checkpoint.
3. Scaling: the same sweep (``--scaling-episodes`` episodes of A* and of the DQN on
   PaperStatic) with the local backend and 1 and 2 workers, and a local Ray runtime of 1 and 2
   CPUs: wall time (pool or Ray start-up included), speed-up against 1 local worker, and that
   speed-up per worker.

Before and after a change, on one machine in one sitting: run it at the old commit from a
worktree (``git worktree add /tmp/before COMMIT``, then ``PYTHONPATH=/tmp/before python
benchmarks/sweep.py`` from /tmp/before) and at the new one (benchmarks/RESULTS.md, "Evaluation
at the machine's limit").

Usage:
    python benchmarks/sweep.py [--episodes 400] [--scaling-episodes 2000] [--skip-scaling]
        [--skip-per-method]
"""

from __future__ import annotations

import argparse
import functools
import tempfile
import time
from pathlib import Path

import numpy as np

from mrpp_bench.experiments import sweep as sweep_module
from mrpp_bench.experiments.spec import EnvEntry, Experiment, Size
from mrpp_bench.experiments.sweep import Chunk, run_chunk, sweep
from mrpp_bench.rollout import play_episodes, play_lockstep

PATHS = ("stacked", "pettingzoo")
GUIDANCE = (("guidance", "cost_to_go"),)  # what the demo checkpoints read
CASES = [
    ("mrpp/PaperStatic-v0", "astar", "astar", ()),
    ("mrpp/PaperStatic-v0", "dqn shared", "dqn:checkpoints/paper_static_shared.pt", ()),
    ("mrpp/PaperStatic-v0", "dqn demo", "dqn:checkpoints/paper_static_demo.pt", GUIDANCE),
    ("mrpp/PaperDynamic-v0", "dstar_lite", "dstar_lite", ()),
    ("mrpp/PaperDynamic-v0", "dqn shared", "dqn:checkpoints/paper_dynamic_shared.pt", ()),
    ("mrpp/PaperDynamic-v0", "dqn demo", "dqn:checkpoints/paper_dynamic_demo.pt", GUIDANCE),
]
FULL_EPISODES = 5000 * 100
CORES = 2


def _chunk(
    env_id: str, label: str, spec: str, overrides: tuple, maps: int, runs: int, base: int
) -> Chunk:
    if spec.startswith("dqn:"):
        spec = f"dqn:{Path(spec.removeprefix('dqn:')).resolve()}"
    return Chunk(0, env_id, overrides, label, spec, base, 0, maps, runs)


def per_method(episodes: int) -> dict[tuple[str, str], float]:
    print(f"## One core: {episodes} episodes per method (10 runs per map), after a warm-up\n")
    print("| env | method | episodes/s (1 core) | robot-decisions per episode | ms per episode |")
    print("|---|---|---|---|---|")
    rates = {}
    for env_id, label, spec, overrides in CASES:
        for path in PATHS:
            # The sweep's worker plays a chunk through play_lockstep (a DQN) or play_episodes
            # (a planner): pick their path.
            stacked = path != "pettingzoo"
            sweep_module.play_lockstep = functools.partial(play_lockstep, stacked=stacked)
            sweep_module.play_episodes = functools.partial(play_episodes, stacked=stacked)
            name = f"{label} ({path})"
            warm_up = _chunk(env_id, label, spec, overrides, 2, 4, 900_000)
            run_chunk(warm_up)  # compile, load, warm caches
            chunk = _chunk(env_id, label, spec, overrides, episodes // 10, 10, 0)
            began = time.perf_counter()
            table = run_chunk(chunk)
            wall = time.perf_counter() - began
            decisions = float(np.sum(table["steps"].to_numpy())) / chunk.episodes
            rates[(env_id, name)] = chunk.episodes / wall
            print(
                f"| {env_id} | {name} | {chunk.episodes / wall:.1f} | {decisions:.1f} | "
                f"{1e3 * wall / chunk.episodes:.2f} |"
            )
    sweep_module.play_lockstep = play_lockstep
    sweep_module.play_episodes = play_episodes
    return rates


def full_protocol(rates: dict[tuple[str, str], float]) -> None:
    for (env_id, name), dqn in rates.items():
        if env_id != "mrpp/PaperStatic-v0" or not name.startswith("dqn"):
            continue
        path = name[name.index("(") :]
        astar = rates[("mrpp/PaperStatic-v0", f"astar {path}")]
        core_s = FULL_EPISODES / astar + FULL_EPISODES / dqn
        print(
            f"\nFull static protocol with {name} and astar {path}: {FULL_EPISODES} episodes "
            f"x (A* at {astar:.1f}/s + DQN at {dqn:.1f}/s per core) = "
            f"{FULL_EPISODES / astar:.0f} + "
            f"{FULL_EPISODES / dqn:.0f} core-seconds = {core_s / 3600:.2f} core-hours; on "
            f"{CORES} cores with perfect scaling {core_s / CORES / 3600:.2f} h"
        )


def _experiment(episodes: int) -> Experiment:
    return Experiment(
        name="bench",
        description="-",
        base_seed=0,
        output_dir="unused",
        record_episodes=0,
        chunk_episodes=100,
        envs=(EnvEntry("mrpp/PaperStatic-v0"),),
        methods=(("astar", "astar"), ("dqn", "dqn:checkpoints/paper_static_shared.pt")),
        sizes=(("quick", Size(episodes // 10, 10)),),
    )


def scaling(episodes: int) -> None:
    experiment = _experiment(episodes)
    print(f"\n## Workers: {episodes} episodes each of A* and DQN on PaperStatic (100 per chunk)\n")
    print("| backend | workers | wall s | episodes/s | speed-up | per worker |")
    print("|---|---|---|---|---|---|")
    base = None
    for backend, workers in (("local", 1), ("local", 2), ("ray", 1), ("ray", 2)):
        with tempfile.TemporaryDirectory() as tmp:
            began = time.perf_counter()
            sweep(experiment, "quick", Path(tmp) / "out", backend, workers, progress=False)
            wall = time.perf_counter() - began
        base = base or wall
        print(
            f"| {backend} | {workers} | {wall:.1f} | {2 * episodes / wall:.1f} | "
            f"{base / wall:.2f}x | {base / wall / workers:.2f} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--scaling-episodes", type=int, default=2000)
    parser.add_argument("--skip-scaling", action="store_true")
    parser.add_argument("--skip-per-method", action="store_true", help="the scaling part only")
    args = parser.parse_args()
    if not args.skip_per_method:
        rates = per_method(args.episodes)
        full_protocol(rates)
    if not args.skip_scaling:
        scaling(args.scaling_episodes)


if __name__ == "__main__":
    main()
