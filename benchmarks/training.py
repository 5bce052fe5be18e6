"""Training speed: collection and whole DQN training, through the PettingZoo wrapper (a) and the
TorchRL-native ``BatchedGridEnv`` (b), on mrpp/PaperStatic-v0 at equal settings.

Collection: robot-transitions per second (robots alive when acting) of random-action experience
for (a) ``PettingZooWrapper`` worlds in a ``SerialEnv`` through a ``Collector``, (b)
``BatchedGridEnv`` through the same ``Collector``, and the raw PettingZoo env in a plain loop
(``benchmarks/training_collection.py`` has the details). Training: ``mrpp_bench.agents.dqn.train``
on the shipped shared config, shortened to ``--frames`` frames, with ``backend = "pettingzoo"``
or ``"batched"``: robot-transitions and gradient updates per second of collection plus learning
(evaluation excluded). 16 worlds, one torch thread (``--threads N`` for the updates and the
training runs), both in the same run. Also the forward and
backward pass of one update for the shared network and the per-robot one, evaluated robot by
robot (as ``MultiRobotQNet`` does) and with ``torch.vmap`` (as ``MultiAgentNetBase`` does); and
one whole update with all robot rows or, ``skip_padding``, the live ones only, at several live
shares (late in training about 0.56 of the rows are live: the rest are finished robots' padding).

Usage:
    python benchmarks/training.py [--frames 4096] [--worlds 16] [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
import training_collection

from mrpp_bench.agents.config import load_train_config
from mrpp_bench.agents.dqn import train

CONFIG = Path(__file__).parents[1] / "experiments" / "train" / "paper_static_shared.toml"


def training_rate(
    backend: str,
    frames: int,
    worlds: int,
    updates_per_batch: int | None = None,
    threads: int = 1,
) -> tuple[float, float]:
    config = load_train_config(CONFIG)
    config = config.replace_train(
        threads=threads,
        updates_per_batch=updates_per_batch or config.train.updates_per_batch,
        backend=backend,
        num_worlds=worlds,
        total_frames=frames,
        learning_starts=512,
        eval_every=frames,
        eval_episodes=1,
        max_minutes=0.0,
    )
    with tempfile.TemporaryDirectory() as out, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the wrapper's PettingZoo-version note
        result = train(config, out)
    return result.robot_transitions / result.wall_s, result.updates / result.wall_s


def update_ms(share_params: bool, vmap: bool = False, repeats: int = 20) -> float:
    """Milliseconds of one forward and backward pass of the Q network over a batch of 32
    frames of 4 robots (what one update of ``DQNLoss`` differentiates)."""
    from mrpp_bench.agents.qnet import MultiRobotQNet, vmap_forward

    net = MultiRobotQNet(4, share_params, (6, 32, 32), 5, (8, 16, 32), (128,))
    forward = (lambda x: vmap_forward(net, x)) if vmap else net
    x = (torch.rand(32, 4, 6, 32, 32, generator=torch.Generator().manual_seed(0)) < 0.2).to(
        torch.uint8
    )
    times = []
    for _ in range(repeats + 2):
        start = time.perf_counter()
        forward(x).square().sum().backward()
        times.append(time.perf_counter() - start)
    return statistics.median(times[2:]) * 1e3


def loss_update_ms(live_share: float, skip_padding: bool, repeats: int = 20) -> float:
    """Milliseconds of one whole DQN update (``DQNLoss`` with Double DQN: three forward passes,
    the backward, the Adam step) of the shipped shared config on 32 frames of 4 robots of
    which ``live_share`` were live when acting, with or without ``skip_padding``."""
    from mrpp_bench.agents.checkpoint import EnvSignature
    from mrpp_bench.agents.dqn import (
        MASK,
        STORED_KEYS,
        live_robot_rows,
        make_learner,
        make_training_env,
    )
    from mrpp_bench.envs.registration import make

    config = load_train_config(CONFIG)
    env = make_training_env(config)
    signature = EnvSignature.of(make(config.env_id), config.env_id)
    learner = make_learner(config, env, signature)
    torch.manual_seed(0)
    frames = env.rollout(2, learner.explore, break_when_any_done=False)
    frames = frames.reshape(-1).select(*STORED_KEYS)[:32].clone()
    generator = torch.Generator().manual_seed(0)
    frames[MASK] = torch.rand(frames[MASK].shape, generator=generator) < live_share
    times = []
    for _ in range(repeats + 3):
        start = time.perf_counter()
        batch = live_robot_rows(frames) if skip_padding else frames.clone()
        loss = learner.loss(batch)["loss"]
        learner.optimiser.zero_grad()
        loss.backward()
        learner.optimiser.step()
        times.append(time.perf_counter() - start)
    env.close()
    return statistics.median(times[3:]) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=4096, help="frames per training run")
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--transitions", type=int, default=16384, help="collection rows")
    parser.add_argument(
        "--updates-per-batch",
        type=int,
        nargs="+",
        default=[None],
        help="gradient updates per 64-frame batch, one or more values (default: the config's, 8)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads for the updates and training runs (default 1, as training's default)",
    )
    args = parser.parse_args()
    if args.threads < 1:
        parser.error(f"--threads must be at least 1, got {args.threads}")
    torch.set_num_threads(1)  # collection: no network runs there
    sys.argv = [
        "training_collection.py",
        "--transitions",
        str(args.transitions),
        "--worlds",
        str(args.worlds),
    ]
    training_collection.main()
    torch.set_num_threads(args.threads)
    print()
    print(f"torch threads for the rest: {args.threads}")
    print("one update's forward + backward, 32 frames x 4 robots (median of 20):")
    for label, share, vmap in (
        ("shared", True, False),
        ("per robot, loop over robots (ours)", False, False),
        ("per robot, torch.vmap (MultiAgentNetBase)", False, True),
    ):
        print(f"  {label:<44}{update_ms(share, vmap):>7.1f} ms")
    print()
    print("one whole update (loss, backward, Adam step), 32 frames x 4 robots (median of 20):")
    print(f"  {'live rows':<12}{'all rows':>10}{'skip_padding':>14}{'ratio':>8}")
    for share in (1.0, 0.75, 0.56, 0.4):
        full, live = loss_update_ms(share, False), loss_update_ms(share, True)
        print(f"  {share:<12.2f}{full:>8.1f}ms{live:>12.1f}ms{full / live:>7.2f}x")
    print()
    print(f"{'training':<12}{'updates/batch':>14}{'robot-transitions/s':>21}{'updates/s':>11}")
    for updates in args.updates_per_batch:
        rates = {}
        for backend in ("pettingzoo", "batched"):
            rates[backend] = training_rate(backend, args.frames, args.worlds, updates, args.threads)
            shown = updates or "config"
            print(f"{backend:<12}{shown!s:>14}{rates[backend][0]:>21.0f}{rates[backend][1]:>11.1f}")
        ratio = rates["batched"][0] / rates["pettingzoo"][0]
        print(f"batched / pettingzoo, end to end: {ratio:.1f}x")


if __name__ == "__main__":
    main()
