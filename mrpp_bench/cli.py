"""The ``mrpp-bench`` command line: ``envs`` lists the ids, ``play`` runs a policy on one."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from mrpp_bench.core.metrics import EpisodeTrace, format_robot_metrics, robot_metrics
from mrpp_bench.envs.registration import PRESETS, make, registered_ids

METHODS = ("random",)


def _cmd_envs(_: argparse.Namespace) -> int:
    width = max(len(env_id) for env_id in registered_ids())
    for env_id in registered_ids():
        print(f"{env_id:<{width}}  {PRESETS[env_id].description}")
    return 0


def _parse_override(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--set takes KEY=VALUE, got {text!r}")
    for cast in (int, float):
        try:
            return key, cast(value)
        except ValueError:
            continue
    return key, value


def _cmd_play(args: argparse.Namespace) -> int:
    overrides = dict(args.set or [])
    env = make(args.env_id, render_mode=args.render, **overrides)
    rng = np.random.default_rng(args.seed)
    _, infos = env.reset(seed=args.seed)
    trace = EpisodeTrace(infos)
    total_reward = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        actions = {agent: int(rng.integers(env.action_space(agent).n)) for agent in env.agents}
        _, rewards, _, _, infos = env.step(actions)
        trace.record(infos)
        for agent, reward in rewards.items():
            total_reward[agent] += reward
        if args.render and args.every_step:
            print(env.render())
    if args.render:
        print(env.render())
    print(f"{args.env_id}  seed {args.seed}  method {args.method}  steps {env.world.t}")
    print(format_robot_metrics(robot_metrics(trace)))
    print("return  " + "  ".join(f"{a}={r:.1f}" for a, r in total_reward.items()))
    env.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mrpp-bench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    envs = sub.add_parser("envs", help="list the registered environment ids")
    envs.set_defaults(func=_cmd_envs)
    play = sub.add_parser("play", help="play one seeded episode and print per-robot metrics")
    play.add_argument("env_id", help="a registered id, e.g. mrpp/PaperStatic-v0")
    play.add_argument("--seed", type=int, default=0, help="reset seed (default 0)")
    play.add_argument("--method", choices=METHODS, default="random", help="policy (default random)")
    play.add_argument("--render", choices=("ansi",), default=None, help="print the last frame")
    play.add_argument(
        "--every-step", action="store_true", help="render every step, not only the last"
    )
    play.add_argument(
        "--set",
        type=_parse_override,
        action="append",
        metavar="KEY=VALUE",
        help="override a config field, e.g. --set num_robots=8 (repeatable)",
    )
    play.set_defaults(func=_cmd_play)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
