"""The ``mrpp-bench`` command line: ``envs`` lists the ids, ``play`` runs a policy on one."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mrpp_bench.baselines.policies import POLICIES, make_policy
from mrpp_bench.core.metrics import format_robot_metrics
from mrpp_bench.envs.registration import PRESETS, make, registered_ids

METHODS = tuple(POLICIES)
ROBOT_COLUMNS = [
    "reached",
    "steps",
    "path_length",
    "optimal_length",
    "path_ratio",
    "cells_visited",
    "expansions",
    "replans",
    "bypasses",
    "decision_ms",
]
EPISODE_COLUMNS = [
    "success",
    "makespan",
    "sum_of_costs",
    "search_range",
    "search_range_planner",
    "search_range_visited",
    "collisions_wall",
    "collisions_obstacle",
    "collisions_robot",
]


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
    from mrpp_bench.experiments.runner import run_episode

    env = make(args.env_id, render_mode=args.render, **dict(args.set or []))

    def show(_: object) -> None:
        if args.render and args.every_step:
            print(env.render())

    result = run_episode(env, make_policy(args.method), args.seed, args.env_id, on_step=show)
    if args.render:
        print(env.render())
    episode = result.episode
    print(
        f"{args.env_id}  seed {args.seed}  method {args.method}  steps {episode.length}  "
        f"success {episode.success}  makespan {episode.makespan}  "
        f"sum_of_costs {episode.sum_of_costs}  search_range {episode.search_range}"
    )
    print(format_robot_metrics(result.robots))
    env.close()
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mrpp_bench.experiments.runner import check_writable, run_episodes, summarize, write_parquet

    if args.out is not None:
        check_writable(args.out)
    if args.method not in METHODS:
        raise SystemExit(f"unknown method {args.method!r}; choose one of {', '.join(METHODS)}")

    def progress(seeds):
        return tqdm(seeds, desc=f"{args.method} on {args.env}", unit="ep", disable=None)

    table = run_episodes(
        args.env, args.method, args.episodes, args.seed, dict(args.set or []), progress=progress
    )
    print(f"{args.env}  method {args.method}  episodes {args.episodes}  seeds {args.seed}..")
    print(f"{'metric':<24}{'n':>6}{'mean':>12}{'95% ±':>10}")
    for row in summarize(table, ROBOT_COLUMNS, EPISODE_COLUMNS):
        print(f"{row.name:<24}{row.n:>6}{row.mean:>12.3f}{row.half_width:>10.3f}")
    if args.out is not None:
        path = write_parquet(table, args.out)
        print(f"wrote {table.num_rows} robot rows to {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mrpp-bench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    envs = sub.add_parser("envs", help="list the registered environment ids")
    envs.set_defaults(func=_cmd_envs)
    play = sub.add_parser("play", help="play one seeded episode and print per-robot metrics")
    play.add_argument("env_id", help="a registered id, e.g. mrpp/PaperStatic-v0")
    play.add_argument("--seed", type=int, default=0, help="reset seed (default 0)")
    play.add_argument("--method", choices=METHODS, default="random", help="method (default random)")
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
    ev = sub.add_parser("eval", help="evaluate a method on many seeded episodes")
    ev.add_argument("--env", required=True, help="a registered id")
    ev.add_argument("--method", required=True, help=f"one of {', '.join(METHODS)}")
    ev.add_argument("--episodes", type=int, default=100, help="episodes (default 100)")
    ev.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    ev.add_argument("--out", default=None, help="write per-robot rows to this Parquet file")
    ev.add_argument("--set", type=_parse_override, action="append", metavar="KEY=VALUE")
    ev.set_defaults(func=_cmd_eval)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, KeyError, OSError) as err:
        # Bad input (ids, configs, files): one line that says what is wrong, no traceback.
        print(f"mrpp-bench: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
