"""The ``mrpp-bench`` command line.

``envs`` lists the ids; ``play`` plays one seeded episode and prints per-robot metrics; ``eval``
evaluates a method on many episodes (summary, Parquet rows); ``record`` and ``figure`` play one
episode with several methods into a Rerun recording or a PNG figure.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mrpp_bench
from mrpp_bench.baselines.policies import POLICIES
from mrpp_bench.core.metrics import format_robot_metrics
from mrpp_bench.envs.registration import PRESETS, check_env_id, make, registered_ids
from mrpp_bench.experiments.runner import ARRIVED, PolicyError, load_method

METHODS = tuple(POLICIES)
#: Summary rows of ``eval``; path means are over the robots that reached their goal.
ROBOT_COLUMNS = [
    "reached",
    "steps" + ARRIVED,
    "path_length" + ARRIVED,
    "optimal_length",
    "path_ratio" + ARRIVED,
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
#: The subcommands and their one-line help, in the order ``--help`` lists them.
COMMANDS = {
    "envs": "list the registered environment ids",
    "play": "play one seeded episode and print per-robot metrics",
    "eval": "evaluate a method on many seeded episodes: summary and Parquet rows",
    "record": "record one seeded episode of several methods to a Rerun .rrd",
    "figure": "draw paths and search areas of several methods to a PNG",
}
METHOD_HELP = f"{', '.join(METHODS)}, or your own policy class as package.module:Class"
COLD_CACHE_NOTICE = (
    "mrpp-bench: first run: compiling numba kernels (seconds to a minute, cached afterwards)"
)
_notice_shown = False


def _cmd_envs(_: argparse.Namespace) -> int:
    width = max(len(env_id) for env_id in registered_ids())
    for env_id in registered_ids():
        print(f"{env_id:<{width}}  {PRESETS[env_id].description}")
    return 0


def _parse_override(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE read as a Python literal (``(1, 4)``, ``8``), else a string."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--set takes KEY=VALUE, got {text!r}")
    try:
        return key, ast.literal_eval(value.strip())
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return key, value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def _numba_cache_dirs() -> list[Path] | None:
    """Where numba caches the package's kernels; None where that cannot be told."""
    package = os.path.dirname(os.path.abspath(__file__))
    folders = [os.path.join(package, name) for name in ("core", "baselines")]
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        # numba's UserProvidedCacheLocator: the folder's name and the SHA-1 of its path.
        return [
            Path(root) / f"{os.path.basename(f)}_{hashlib.sha1(f.encode()).hexdigest()}"
            for f in folders
        ]
    caches = [Path(f) / "__pycache__" for f in folders]
    if not all(os.access(c if c.exists() else c.parent, os.W_OK) for c in caches):
        return None  # numba caches elsewhere (a user-wide folder)
    return caches


def cold_cache() -> bool:
    """True if numba has cached none of the package's kernels yet (no ``*.nbi`` index)."""
    folders = _numba_cache_dirs()
    if folders is None:
        return False
    return not any(any(folder.glob("*.nbi")) for folder in folders if folder.is_dir())


def _announce_compilation() -> None:
    """Say once, on stderr, that the first run compiles the kernels."""
    global _notice_shown
    if not _notice_shown and cold_cache():
        print(COLD_CACHE_NOTICE, file=sys.stderr, flush=True)
    _notice_shown = True


def _load_methods(specs: Sequence[str]) -> dict[str, Any]:
    """``{spec: policy}``; ``package.module:Class`` is looked for in the current folder too."""
    if any(":" in spec for spec in specs) and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    return {spec: load_method(spec) for spec in specs}


def _env_id(args: argparse.Namespace) -> str:
    env_id = args.env
    positional = getattr(args, "env_id", None)
    if positional is not None:
        if env_id is not None and env_id != positional:
            raise ValueError(f"two env ids, {positional!r} and --env {env_id!r}: give one")
        env_id = positional
    if env_id is None:
        raise ValueError("no env id: give --env ID (`mrpp-bench envs` lists them)")
    check_env_id(env_id)
    return env_id


def _cmd_play(args: argparse.Namespace) -> int:
    from mrpp_bench.experiments.runner import run_episode

    env_id = _env_id(args)
    policy = _load_methods([args.method])[args.method]
    env = make(env_id, render_mode=args.render, **dict(args.set or []))

    def show(_: object) -> None:
        if args.render and args.every_step:
            print(env.render())

    _announce_compilation()
    result = run_episode(env, policy, args.seed, env_id, on_step=show)
    if args.render:
        print(env.render())
    episode = result.episode
    print(
        f"{env_id}  seed {args.seed}  method {args.method}  steps {episode.length}  "
        f"success {episode.success}  makespan {episode.makespan}  "
        f"sum_of_costs {episode.sum_of_costs}  search_range {episode.search_range}"
    )
    print(format_robot_metrics(result.robots))
    env.close()
    return 0


def _parse_methods(text: str) -> list[str]:
    methods = [m.strip() for m in text.split(",") if m.strip()]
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
        raise ValueError(f"-o {out} is a folder: give a file name ending in {suffix}")
    _require_writable(out.parent, "into")
    return out


def _check_output_dir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--record-dir {out} is a file: recordings go into a folder")
    _require_writable(out, "recordings into")
    return out


def _recording_name(env_id: str, seed: int, method: str) -> str:
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in method)
    return f"{env_id.replace('/', '_')}-seed{seed}-{safe}.rrd"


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
    """Check the inputs and output path, then play the (env, seed) episode with every method."""
    env_id = _env_id(args)
    policies = _load_methods(_parse_methods(args.methods))
    out = _check_output_file(args.out, suffix)
    _require_record_extra()
    from mrpp_bench.experiments.runner import run_methods

    _announce_compilation()
    obstacles, results = run_methods(env_id, args.seed, policies, dict(args.set or []))
    traces = {method: r.trace for method, r in results.items()}
    return env_id, out, obstacles, results, traces


def _cmd_record(args: argparse.Namespace) -> int:
    env_id, out, obstacles, results, traces = _play_methods(args, ".rrd")
    from mrpp_bench.recording.rerun_recording import write_recording

    write_recording(out, env_id, args.seed, obstacles, traces)
    for method, result in results.items():
        e = result.episode
        print(
            f"{method:<12} success {e.success}  search_range {e.search_range}  "
            f"makespan {e.makespan}  sum_of_costs {e.sum_of_costs}"
        )
    print(f"wrote {out}  (open it with: rerun {out})")
    return 0


def _cmd_figure(args: argparse.Namespace) -> int:
    env_id, out, obstacles, _, traces = _play_methods(args, ".png")
    from mrpp_bench.recording.figures import draw_figure

    draw_figure(out, f"{env_id}  seed {args.seed}", obstacles, traces)
    print(f"wrote {out}")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mrpp_bench.experiments.runner import run_episodes, summarize, write_parquet

    env_id = _env_id(args)
    policy = _load_methods([args.method])[args.method]
    if args.out is not None:
        _check_output_file(args.out, ".parquet")
    on_recorded = None
    if args.record_dir is not None and not args.record_first:
        raise ValueError("--record-dir needs --record-first K, the number of episodes to record")
    if args.record_first:
        if args.record_dir is None:
            raise ValueError("--record-first needs --record-dir DIR, the folder for recordings")
        record_dir = _check_output_dir(args.record_dir)
        _require_record_extra()
        from mrpp_bench.recording.rerun_recording import write_recording

        def on_recorded(result, obstacles) -> None:
            name = _recording_name(env_id, result.seed, args.method)
            write_recording(
                record_dir / name, env_id, result.seed, obstacles, {args.method: result.trace}
            )

    def progress(seeds):
        return tqdm(seeds, desc=f"{args.method} on {env_id}", unit="ep", disable=None)

    _announce_compilation()
    table = run_episodes(
        env_id,
        args.method,
        args.episodes,
        args.seed,
        dict(args.set or []),
        progress=progress,
        policy=policy,
        record_first=args.record_first,
        on_recorded=on_recorded,
    )
    last = args.seed + args.episodes - 1
    config_hash = table["config_hash"][0].as_py()
    print(
        f"{env_id}  method {args.method}  episodes {args.episodes}  seeds {args.seed}..{last}  "
        f"config {config_hash}"
    )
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


def _add_env_and_seed(cmd: argparse.ArgumentParser, required: bool = True) -> None:
    cmd.add_argument("--env", required=required, help="a registered id, e.g. mrpp/PaperStatic-v0")
    cmd.add_argument("--seed", type=_seed, default=0, help="reset seed, >= 0 (default 0)")


def _add_set(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument(
        "--set",
        type=_parse_override,
        action="append",
        metavar="KEY=VALUE",
        help="override a config field (repeatable); VALUE is read as a Python literal, e.g. "
        "--set num_robots=8 --set 'num_moving=(1,4)' --set map_path=maps/room.map",
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``mrpp-bench`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="mrpp-bench",
        description="Multi-robot path planning benchmark: environments, planners, evaluation.",
        epilog="`mrpp-bench COMMAND --help` gives a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {mrpp_bench.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, title="commands", metavar="COMMAND")
    envs = sub.add_parser("envs", help=COMMANDS["envs"], description=COMMANDS["envs"])
    envs.set_defaults(func=_cmd_envs)

    play = sub.add_parser("play", help=COMMANDS["play"], description=COMMANDS["play"])
    play.add_argument("env_id", nargs="?", metavar="ENV", help="the env id (the same as --env)")
    _add_env_and_seed(play, required=False)
    play.add_argument("--method", default="random", help=f"{METHOD_HELP} (default random)")
    play.add_argument("--render", choices=("ansi",), default=None, help="print the last frame")
    play.add_argument(
        "--every-step", action="store_true", help="render every step, not only the last"
    )
    _add_set(play)
    play.set_defaults(func=_cmd_play)

    ev = sub.add_parser("eval", help=COMMANDS["eval"], description=COMMANDS["eval"])
    _add_env_and_seed(ev)
    ev.add_argument("--method", required=True, help=METHOD_HELP)
    ev.add_argument("--episodes", type=_positive, default=100, help="episodes, >= 1 (default 100)")
    ev.add_argument("-o", "--out", default=None, help="write per-robot rows to this Parquet file")
    _add_set(ev)
    ev.add_argument(
        "--record-first",
        type=_seed,
        default=0,
        metavar="K",
        help="record the first K episodes (needs --record-dir)",
    )
    ev.add_argument("--record-dir", default=None, metavar="DIR", help="folder for the recordings")
    ev.set_defaults(func=_cmd_eval)

    for name, suffix, func in (("record", ".rrd", _cmd_record), ("figure", ".png", _cmd_figure)):
        cmd = sub.add_parser(name, help=COMMANDS[name], description=COMMANDS[name])
        _add_env_and_seed(cmd)
        cmd.add_argument(
            "--methods",
            default="astar,dstar_lite",
            help=f"comma-separated, from {METHOD_HELP} (default astar,dstar_lite)",
        )
        cmd.add_argument(
            "-o", "--out", "--output", dest="out", required=True, help=f"output file ({suffix})"
        )
        _add_set(cmd)
        cmd.set_defaults(func=func)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
        status = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return status
    except BrokenPipeError:
        # The reader went away (`mrpp-bench envs | head -1`): stop quietly. Python's "Note on
        # SIGPIPE": point stdout at devnull so that the final flush at exit cannot fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except (ValueError, KeyError, OSError, PolicyError) as err:
        # Bad input (ids, configs, files, methods): one line that says what is wrong.
        print(f"mrpp-bench: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
