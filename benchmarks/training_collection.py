"""Collection throughput for training: robot-transitions per second on mrpp/PaperStatic-v0.

Three ways to collect random-action experience, each for the same number of robot rows
(``--transitions``; an env step of the 4-robot id is 4 rows, padding rows of finished robots
included), resets counted in the time, median of ``RUNS`` runs, ``torch.set_num_threads(1)``:

1. ``raw``: the PettingZoo env in a plain Python loop, one numpy call for the random actions of
   a step, ``reset()`` when ``env.agents`` is empty;
2. ``wrapper``: ``torchrl.envs.PettingZooWrapper`` (``use_mask=True``,
   ``categorical_actions=True``, ``done_on_any=False``) through a ``Collector`` whose policy
   draws the random actions with one ``torch.randint`` a step (``RandomActions``; the
   ``Collector``'s own ``policy=None`` draws them from the action spec, which costs about as
   much as the batched env's step);
3. ``batched``: ``BatchedGridEnv`` with 16 worlds through the same ``Collector``;
4. for reference, ``BatchedGridEnv`` alone: ``step_and_maybe_reset`` in a plain loop, random
   actions from ``RandomActions`` called directly (no policy module, nothing stored), to show
   what the ``Collector`` itself costs (it stores observation and next observation of every row).
   Both collectors run with ``return_same_td=True``, as training does (each batch goes into the
   replay buffer at once), which saves a clone of every batch.

The cases run interleaved (one run of each, three times over) so that a change in the load of
the machine hits them alike.

``live/s`` counts the transitions of robots live when acting (the actions the env uses: for
``raw`` the robots in ``env.agents``, for the collectors the ``("robot", "mask")`` entries);
``rows/s`` counts every robot row. Collector construction (one reset) is outside the time.

Usage:
    python benchmarks/training_collection.py [--transitions 16384] [--worlds 16]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from collections.abc import Callable

import numpy as np
import torch

from mrpp_bench.envs.mrpp_env import NUM_ACTIONS

ENV_ID = "mrpp/PaperStatic-v0"
RUNS = 3


def run_raw(transitions: int, seed: int) -> tuple[float, int, int]:
    """Seconds, live transitions and rows of one run of the plain PettingZoo loop."""
    import mrpp_bench

    env = mrpp_bench.make(ENV_ID)
    n = len(env.possible_agents)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    live = 0
    start = time.perf_counter()
    for _ in range(transitions // n):
        if not env.agents:
            env.reset()
        agents = env.agents
        actions = dict(zip(agents, rng.integers(0, 5, size=len(agents)).tolist(), strict=True))
        live += len(agents)
        env.step(actions)
    elapsed = time.perf_counter() - start
    return elapsed, live, transitions // n * n


class RandomActions(torch.nn.Module):
    """Uniform random actions for every robot row, one ``torch.randint`` call (the raw loop
    also draws a step's actions with one call)."""

    def __init__(self, seed: int) -> None:
        super().__init__()
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, mask: torch.Tensor) -> torch.Tensor:
        return torch.randint(0, NUM_ACTIONS, mask.shape, generator=self.generator)


def run_collector(
    make_env: Callable[[], object], transitions: int, frames_per_batch: int, seed: int
) -> tuple[float, int, int]:
    """Seconds, live transitions and rows of one run of a ``Collector`` with random actions."""
    from tensordict.nn import TensorDictModule

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torchrl's deprecations and the PettingZoo version
        from torchrl.collectors import Collector

        env = make_env()
    n = env.full_action_spec["robot", "action"].shape[-1]
    frames = transitions // n  # a frame is one world step of n robot rows
    collector = Collector(
        env,
        policy=TensorDictModule(
            RandomActions(seed), in_keys=[("robot", "mask")], out_keys=[("robot", "action")]
        ),
        frames_per_batch=frames_per_batch,
        total_frames=frames,
        auto_register_policy_transforms=False,
        return_same_td=True,  # as training uses it: each batch is copied out at once
        track_traj_ids=False,  # as training uses it
    )
    live = rows = 0
    start = time.perf_counter()
    for batch in collector:
        mask = batch["robot", "mask"]
        live += int(mask.sum())
        rows += mask.numel()
    elapsed = time.perf_counter() - start
    collector.shutdown()
    return elapsed, live, rows


def run_batched_loop(make_env: Callable[[], object], transitions: int, seed: int):
    """Seconds, live transitions and rows of ``step_and_maybe_reset`` in a plain loop."""
    env = make_env()
    worlds, n = env.batch_size[0], env.num_robots
    random_actions = RandomActions(seed)
    td = env.reset()
    live = rows = 0
    start = time.perf_counter()
    for _ in range(transitions // (worlds * n)):
        live += int(td["robot", "mask"].sum())
        rows += worlds * n
        td["robot", "action"] = random_actions(td["robot", "mask"])
        _, td = env.step_and_maybe_reset(td)
    return time.perf_counter() - start, live, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--transitions", type=int, default=16384, help="robot rows per run (default 16384)"
    )
    parser.add_argument("--worlds", type=int, default=16, help="BatchedGridEnv worlds (16)")
    args = parser.parse_args()
    torch.set_num_threads(1)

    from torchrl.envs import PettingZooWrapper

    import mrpp_bench
    from mrpp_bench.envs.torchrl_env import BatchedGridEnv

    transitions, worlds = args.transitions, args.worlds
    per_batch = 64  # world steps per collector batch (per world for the batched env)

    def wrapper(seed: int) -> PettingZooWrapper:
        return PettingZooWrapper(
            mrpp_bench.make(ENV_ID),
            use_mask=True,
            categorical_actions=True,
            done_on_any=False,
            seed=seed,
        )

    cases = {
        "raw PettingZoo loop": lambda seed: run_raw(transitions, seed),
        "PettingZooWrapper + Collector": lambda seed: run_collector(
            lambda: wrapper(seed), transitions, per_batch * 4, seed
        ),
        f"BatchedGridEnv({worlds}) + Collector": lambda seed: run_collector(
            lambda: BatchedGridEnv(ENV_ID, num_worlds=worlds, seed=seed),
            transitions,
            per_batch * worlds,
            seed,
        ),
        f"BatchedGridEnv({worlds}), no Collector": lambda seed: run_batched_loop(
            lambda: BatchedGridEnv(ENV_ID, num_worlds=worlds, seed=seed), transitions, seed
        ),
    }
    live_rates: dict[str, list[float]] = {label: [] for label in cases}
    row_rates: dict[str, list[float]] = {label: [] for label in cases}
    rows_per_run: dict[str, int] = {}
    for seed in range(RUNS):
        for label, run in cases.items():
            elapsed, live, rows = run(seed)
            live_rates[label].append(live / elapsed)
            row_rates[label].append(rows / elapsed)
            rows_per_run[label] = rows
    raw_live = statistics.median(live_rates["raw PettingZoo loop"])
    wrapper_live = statistics.median(live_rates["PettingZooWrapper + Collector"])
    print(f"{ENV_ID}, torch threads {torch.get_num_threads()}, median of {RUNS} runs")
    print(
        f"{'path':<36}{'rows/run':>10}{'live/s':>10}{'rows/s':>10}{'vs raw':>8}{'vs wrapper':>11}"
    )
    for label in cases:
        live = statistics.median(live_rates[label])
        print(
            f"{label:<36}{rows_per_run[label]:>10}{live:>10.0f}"
            f"{statistics.median(row_rates[label]):>10.0f}{live / raw_live:>7.2f}x"
            f"{live / wrapper_live:>10.1f}x"
        )


if __name__ == "__main__":
    main()
