"""Replay buffer: observations stored as bytes (a plain ``LazyTensorStorage``) against one bit a
cell (``mrpp_bench.agents.replay``), on mrpp/PaperStatic-v0 frames as training stores them.

Frames come from ``BatchedGridEnv`` (16 worlds, random actions), 64 a batch, as the shipped
configs collect them. Measured per batch: ``extend`` (store 64 frames), ``sample`` (32 frames,
one update's worth), and the bytes a stored frame takes in ``resume.pt``. One torch thread.

Usage:
    python benchmarks/replay.py [--batches 200] [--samples 500]
"""

from __future__ import annotations

import argparse
import io
import statistics
import time

import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from mrpp_bench.agents.dqn import OBS, STORED_KEYS
from mrpp_bench.agents.replay import make_replay_buffer
from mrpp_bench.envs.torchrl_env import BatchedGridEnv

ENV_ID = "mrpp/PaperStatic-v0"


def frames(batches: int) -> list:
    env = BatchedGridEnv(ENV_ID, num_worlds=16, seed=0)
    torch.manual_seed(0)
    # No policy: the collector draws random actions (what training stores early on).
    collector = Collector(env, None, frames_per_batch=64, total_frames=64 * batches)
    out = [batch.reshape(-1).select(*STORED_KEYS).clone() for batch in collector]
    collector.shutdown()
    return out


def measure(buffer: TensorDictReplayBuffer, data: list, samples: int) -> dict[str, float]:
    buffer.extend(data[0])  # the lazy storage allocates on the first extend
    started = time.perf_counter()
    for batch in data[1:]:
        buffer.extend(batch)
    extend_ms = (time.perf_counter() - started) * 1000 / (len(data) - 1)
    timings = []
    for _ in range(samples):
        started = time.perf_counter()
        buffer.sample()
        timings.append(time.perf_counter() - started)
    state = io.BytesIO()
    torch.save(buffer.state_dict(), state)
    return {
        "extend_ms": extend_ms,
        "sample_ms": statistics.median(timings) * 1000,
        "kb_per_frame": state.tell() / len(buffer) / 1000,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, default=200, help="64-frame batches stored")
    parser.add_argument("--samples", type=int, default=500, help="32-frame samples timed")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = frames(args.batches)
    capacity = 64 * args.batches  # full at the end, so resume.pt holds only stored frames
    shape = tuple(data[0][OBS].shape[-3:])
    results = {
        "bytes (LazyTensorStorage)": measure(
            TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=32),
            data,
            args.samples,
        ),
        "one bit a cell (agents/replay.py)": measure(
            make_replay_buffer(capacity, 32, [OBS, ("next", *OBS)], shape), data, args.samples
        ),
    }
    print(f"{ENV_ID}, {capacity} frames, observations {shape}, torch {torch.__version__}")
    print("| storage | extend 64 frames (ms) | sample 32 frames (ms) | resume.pt KB/frame |")
    print("|---|---|---|---|")
    for name, row in results.items():
        print(
            f"| {name} | {row['extend_ms']:.2f} | {row['sample_ms']:.2f} | "
            f"{row['kb_per_frame']:.1f} |"
        )


if __name__ == "__main__":
    main()
