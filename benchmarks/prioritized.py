"""Prioritized replay: the cost of ``ProportionalSampler`` (``mrpp_bench.agents.replay``) per draw
and per priority update, against a buffer of ``--frames`` stored frames.

TorchRL's own ``PrioritizedSampler`` keeps its sums in a segment tree from its compiled
extension, which does not load with torch 2.13's CPU build; ours draws with ``torch.multinomial``
over a flat array, ``O(N)`` a draw. A DQN update on PaperStatic costs 50-60 ms (``RESULTS.md``,
Training): the draw must stay far below that. One torch thread.

Usage:
    python benchmarks/prioritized.py [--frames 80000] [--draws 500]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from tensordict import TensorDict

from mrpp_bench.agents.replay import make_replay_buffer

OBS = ("robot", "observation")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=80_000)
    parser.add_argument("--draws", type=int, default=500)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    buffer = make_replay_buffer(args.frames, None, [OBS], (1, 1, 8), prioritized=(0.6, 0.4))
    buffer.extend(
        TensorDict({OBS: torch.zeros(args.frames, 1, 1, 1, 8, dtype=torch.uint8)}, [args.frames])
    )
    buffer.update_priority(torch.arange(args.frames), torch.rand(args.frames))
    sampler, storage = buffer._sampler, buffer._storage
    draw, update = [], []
    for _ in range(args.draws):
        start = time.perf_counter()
        index, _ = sampler.sample(storage, 24)  # the agent rows of a 32-frame demo batch
        draw.append(time.perf_counter() - start)
        start = time.perf_counter()
        sampler.update_priority(index, torch.rand(24))
        update.append(time.perf_counter() - start)
    print(
        f"{args.frames} frames: draw of 24 {statistics.median(draw) * 1e3:.2f} ms (median), "
        f"priority update {statistics.median(update) * 1e3:.3f} ms"
    )


if __name__ == "__main__":
    main()
