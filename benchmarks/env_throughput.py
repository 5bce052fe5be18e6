"""Environment throughput of mrpp-bench against POGEMA 1.4.0, through the PettingZoo Parallel API.

Protocol (the same code runs for both suites): random actions drawn with one numpy call per step,
64-step episodes with a fresh map at every reset, resets counted in the time, median of 5 runs.
Env-steps/s counts ``step`` calls; agent-steps/s counts the actions sent (live agents).

POGEMA pins an old numpy, so this script builds its own virtual environment for it
(``benchmarks/.pogema-venv``, once) and runs itself there in a subprocess with ``--pogema``.

Usage:
    python benchmarks/env_throughput.py            # our envs, then POGEMA, then the ratio table
    python benchmarks/env_throughput.py --no-pogema
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
import venv
from collections.abc import Callable
from pathlib import Path

import numpy as np

EPISODE_STEPS = 64
RUNS = 5
POGEMA_VENV = Path(__file__).resolve().parent / ".pogema-venv"
POGEMA_PACKAGES = ["pogema==1.4.0", "pettingzoo==1.23.1"]

#: (label, mrpp-bench id, POGEMA GridConfig kwargs or None when POGEMA has no counterpart)
CASES: list[tuple[str, str, dict | None]] = [
    ("4 robots 32x32", "mrpp/Random-32x32-4r-v0", {"num_agents": 4, "size": 32}),
    ("64 robots 64x64", "mrpp/Random-64x64-64r-v0", {"num_agents": 64, "size": 64}),
    ("PaperStatic", "mrpp/PaperStatic-v0", None),
    ("PaperDynamic", "mrpp/PaperDynamic-v0", None),
]


def measure(make_env: Callable[[], object], steps: int, seed: int = 0) -> dict[str, float]:
    """Median env-steps/s and agent-steps/s over ``RUNS`` runs of ``steps`` steps each."""
    env = make_env()
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    env_rates, agent_rates = [], []
    for _ in range(RUNS):
        env.reset()
        agent_steps = 0
        start = time.perf_counter()
        for _ in range(steps):
            if not env.agents:
                env.reset()
            agents = env.agents
            actions = dict(zip(agents, rng.integers(0, 5, size=len(agents)).tolist(), strict=True))
            agent_steps += len(agents)
            env.step(actions)
        elapsed = time.perf_counter() - start
        env_rates.append(steps / elapsed)
        agent_rates.append(agent_steps / elapsed)
    return {
        "env_steps_per_s": statistics.median(env_rates),
        "agent_steps_per_s": statistics.median(agent_rates),
    }


def measure_reset(make_env: Callable[[], object], resets: int = 100) -> float:
    """Median milliseconds of one ``reset`` (new map) over ``RUNS`` runs."""
    env = make_env()
    env.reset(seed=0)
    times = []
    for _ in range(RUNS):
        start = time.perf_counter()
        for _ in range(resets):
            env.reset()
        times.append((time.perf_counter() - start) / resets * 1e3)
    return statistics.median(times)


def run_mrpp(steps: int) -> dict[str, dict[str, float]]:
    import mrpp_bench

    results = {}
    for label, env_id, _ in CASES:

        def make(env_id: str = env_id) -> object:
            return mrpp_bench.make(env_id, max_steps=EPISODE_STEPS)

        results[label] = measure(make, steps) | {"reset_ms": measure_reset(make)}
    return results


def run_pogema(steps: int) -> dict[str, dict[str, float]]:
    """Runs inside POGEMA's venv (``--pogema``)."""
    from pogema import GridConfig, pogema_v0

    results = {}
    for label, _, kwargs in CASES:
        if kwargs is None:
            continue

        def make(kwargs: dict = kwargs) -> object:
            config = GridConfig(
                **kwargs,
                density=0.2,
                obs_radius=5,
                max_episode_steps=EPISODE_STEPS,
                on_target="finish",
                integration="PettingZoo",
                seed=None,  # a new map at every reset, as ours
            )
            return pogema_v0(config)

        results[label] = measure(make, steps) | {"reset_ms": measure_reset(make)}
    return results


def ensure_pogema_venv() -> Path:
    python = POGEMA_VENV / "bin" / "python"
    if not python.exists():
        print(f"creating {POGEMA_VENV} with {' '.join(POGEMA_PACKAGES)} ...", file=sys.stderr)
        venv.create(POGEMA_VENV, with_pip=True)
        subprocess.run(
            [str(python), "-m", "pip", "install", "--quiet", *POGEMA_PACKAGES], check=True
        )
    return python


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="steps per run (default 4000)")
    parser.add_argument("--no-pogema", action="store_true", help="skip the POGEMA comparison")
    parser.add_argument("--pogema", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pogema:
        print(json.dumps(run_pogema(args.steps)))
        return

    ours = run_mrpp(args.steps)
    theirs: dict[str, dict[str, float]] = {}
    if not args.no_pogema:
        python = ensure_pogema_venv()
        out = subprocess.run(
            [str(python), __file__, "--pogema", "--steps", str(args.steps)],
            check=True,
            capture_output=True,
            text=True,
        )
        theirs = json.loads(out.stdout.strip().splitlines()[-1])

    print(
        f"{'case':<18}{'env id':<28}{'env-steps/s':>12}{'agent-steps/s':>15}{'reset ms':>10}"
        f"{'POGEMA env-steps/s':>20}{'POGEMA reset ms':>17}{'ratio':>7}"
    )
    for label, env_id, _ in CASES:
        row = ours[label]
        line = (
            f"{label:<18}{env_id:<28}{row['env_steps_per_s']:>12.0f}"
            f"{row['agent_steps_per_s']:>15.0f}{row['reset_ms']:>10.2f}"
        )
        if label in theirs:
            peer = theirs[label]
            ratio = row["env_steps_per_s"] / peer["env_steps_per_s"]
            line += f"{peer['env_steps_per_s']:>20.0f}{peer['reset_ms']:>17.2f}{ratio:>6.2f}x"
        print(line)


if __name__ == "__main__":
    main()
