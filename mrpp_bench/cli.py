"""The ``mrpp-bench`` command line: ``envs`` lists the ids, ``play`` runs a policy on one."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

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


def _parse_methods(text: str) -> list[str]:
    methods = [m.strip() for m in text.split(",") if m.strip()]
    for method in methods:
        if method == "dqn" or method.startswith("dqn:"):
            raise ValueError(
                f"method {method!r}: learned DQN policies come with mrpp_bench.agents, which this "
                f"version does not have yet; use {', '.join(METHODS)}"
            )
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if not methods:
        raise ValueError("--methods is empty: give e.g. --methods astar,dstar_lite")
    return methods


def _require_writable(out: Path, what: str) -> None:
    # The nearest folder that exists is where the missing ones would be created.
    folder = out
    while not folder.exists():
        folder = folder.parent
    if not os.access(folder, os.W_OK):
        raise ValueError(f"cannot write {what} {out}: {folder} is not writable")


def _check_output_file(path: str, suffix: str) -> Path:
    """Fail before any episode runs if ``path`` cannot be written."""
    out = Path(path)
    if out.is_dir():
        raise ValueError(f"{out} is a folder: give a file name ending in {suffix}")
    _require_writable(out.parent, "into")
    return out


def _check_output_dir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"-o {out} is a file: recordings go into a folder")
    _require_writable(out, "recordings into")
    return out


def _recording_name(env_id: str, seed: int, method: str) -> str:
    return f"{env_id.replace('/', '_')}-seed{seed}-{method}.rrd"


def _require_record_extra() -> None:
    try:
        import matplotlib  # noqa: F401
        import rerun  # noqa: F401
    except ImportError as err:
        raise ValueError(
            f"{err.name} is missing: recordings and figures need the record extra, "
            "pip install 'mrpp-bench[record]'"
        ) from err


def _play_methods(args: argparse.Namespace, suffix: str):
    """Check the output path, then play the (env, seed) episode with every method."""
    methods = _parse_methods(args.methods)
    out = _check_output_file(args.output, suffix)
    _require_record_extra()
    from mrpp_bench.experiments.runner import run_methods

    obstacles, results = run_methods(args.env, args.seed, methods, dict(args.set or []))
    return out, obstacles, results, {method: r.trace for method, r in results.items()}


def _cmd_record(args: argparse.Namespace) -> int:
    out, obstacles, results, traces = _play_methods(args, ".rrd")
    from mrpp_bench.recording.rerun_recording import write_recording

    write_recording(out, args.env, args.seed, obstacles, traces)
    for method, result in results.items():
        e = result.episode
        print(
            f"{method:<12} success {e.success}  search_range {e.search_range}  "
            f"makespan {e.makespan}  sum_of_costs {e.sum_of_costs}"
        )
    print(f"wrote {out}  (open it with: rerun {out})")
    return 0


def _cmd_figure(args: argparse.Namespace) -> int:
    out, obstacles, _, traces = _play_methods(args, ".png")
    from mrpp_bench.recording.figures import draw_figure

    draw_figure(out, f"{args.env}  seed {args.seed}", obstacles, traces)
    print(f"wrote {out}")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mrpp_bench.experiments.runner import run_episodes, summarize, write_parquet

    if args.method not in METHODS:
        raise ValueError(f"unknown method {args.method!r}; choose one of {', '.join(METHODS)}")
    if args.out is not None:
        _check_output_file(args.out, ".parquet")
    on_recorded = None
    if args.record_first:
        if args.record_dir is None:
            raise ValueError("--record-first needs -o DIR, the folder for the recordings")
        record_dir = _check_output_dir(args.record_dir)
        _require_record_extra()
        from mrpp_bench.recording.rerun_recording import write_recording

        def on_recorded(result, obstacles) -> None:
            name = _recording_name(args.env, result.seed, args.method)
            write_recording(
                record_dir / name, args.env, result.seed, obstacles, {args.method: result.trace}
            )

    def progress(seeds):
        return tqdm(seeds, desc=f"{args.method} on {args.env}", unit="ep", disable=None)

    table = run_episodes(
        args.env,
        args.method,
        args.episodes,
        args.seed,
        dict(args.set or []),
        progress=progress,
        record_first=args.record_first,
        on_recorded=on_recorded,
    )
    print(f"{args.env}  method {args.method}  episodes {args.episodes}  seeds {args.seed}..")
    print(f"{'metric':<24}{'n':>6}{'mean':>12}{'95% ±':>10}")
    for row in summarize(table, ROBOT_COLUMNS, EPISODE_COLUMNS):
        print(f"{row.name:<24}{row.n:>6}{row.mean:>12.3f}{row.half_width:>10.3f}")
    if args.out is not None:
        path = write_parquet(table, args.out)
        print(f"wrote {table.num_rows} robot rows to {path}")
    if args.record_first:
        count = min(args.record_first, args.episodes)
        print(f"recorded the first {count} episodes in {args.record_dir}")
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
    ev.add_argument(
        "--record-first", type=int, default=0, metavar="K", help="record the first K episodes"
    )
    ev.add_argument("-o", "--record-dir", default=None, help="folder for the recordings")
    ev.set_defaults(func=_cmd_eval)
    for name, helptext, suffix in (
        ("record", "record one seeded episode of several methods to a Rerun .rrd", ".rrd"),
        ("figure", "draw paths and search areas of several methods to a PNG", ".png"),
    ):
        cmd = sub.add_parser(name, help=helptext)
        cmd.add_argument("--env", required=True, help="a registered id")
        cmd.add_argument("--seed", type=int, default=0, help="reset seed (default 0)")
        cmd.add_argument(
            "--methods",
            default="astar,dstar_lite",
            help=f"comma-separated, from {', '.join(METHODS)} (default astar,dstar_lite)",
        )
        cmd.add_argument("-o", "--output", required=True, help=f"output file ({suffix})")
        cmd.add_argument("--set", type=_parse_override, action="append", metavar="KEY=VALUE")
        cmd.set_defaults(func=_cmd_record if name == "record" else _cmd_figure)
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
