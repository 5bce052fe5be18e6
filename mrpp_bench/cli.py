"""The ``mrpp-bench`` command line.

``envs`` lists the ids; ``play`` plays one seeded episode and prints per-robot metrics; ``eval``
evaluates a method on many episodes (summary, Parquet rows); ``record`` and ``figure`` play one
episode with several methods into a Rerun recording or a PNG figure; ``train`` trains a DQN
from a TOML config; ``sweep`` runs an experiment file and ``report`` writes its tables.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import os
import re
import signal
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mrpp_bench
from mrpp_bench.baselines.policies import POLICIES
from mrpp_bench.core.metrics import format_robot_metrics
from mrpp_bench.envs.registration import PRESETS, check_env_id, make, registered_ids
from mrpp_bench.experiments.runner import ARRIVED, load_method
from mrpp_bench.rollout import PolicyError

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
    "soc_over_lb",
    "solver_solved",
    "solver_ms",
]
#: What ``eval`` prints for lifelong ids (``on_goal="next"``): throughput and service time,
#: not the first-goal metrics (success, makespan, sum of costs), which say little there.
LIFELONG_ROBOT_COLUMNS = ["cells_visited", "expansions", "replans", "decision_ms"]
LIFELONG_COLUMNS = [
    "throughput",
    "goals_per_robot",
    "service_time",
    "service_lb",
    "service_time_all",
    "service_lb_all",
    "open_age",
    "robots_no_goal",
    "throughput_min_window",
    "collisions_wall",
    "collisions_obstacle",
    "collisions_robot",
    "search_range",
]
#: The subcommands and their one-line help, in the order ``--help`` lists them.
COMMANDS = {
    "envs": "list the registered environment ids",
    "play": "play one seeded episode and print per-robot metrics",
    "eval": "evaluate a method on many seeded episodes: summary and Parquet rows",
    "record": "record one seeded episode of several methods to a Rerun .rrd or an animated .gif",
    "figure": "draw paths and search areas of several methods to a PNG",
    "train": "train a DQN (TorchRL) from a TOML config: checkpoints, logs, learning curves",
    "select": "re-score a training run's snapshots on more validation episodes; keep the best",
    "sweep": "run an experiment file (experiments/*.toml): chunked Parquet results, a report",
    "report": "write report.md and figures (the study's tables) from a sweep's results folder",
    "movingai": "the MovingAI benchmark on a folder of .map/.scen files: success against agents",
}
METHOD_HELP = (
    f"{', '.join(METHODS)} (NAME@key=value sets options, e.g. lacam@max_iterations=1000), "
    "dqn:CHECKPOINT (dqn:CHECKPOINT@eps=0.05 for seeded epsilon, @shield=pibt for the "
    "collision shield, both as @eps=0.05,shield=pibt), or your "
    "own policy class as package.module:Class"
)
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


def _int_at_least(minimum: int):
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be an integer >= {minimum}, got {text!r}"
            ) from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {value}")
        return value

    return parse


_seed = _int_at_least(0)
_positive = _int_at_least(1)


#: The package folders whose modules hold numba kernels.
_KERNEL_FOLDERS = ("core", "baselines")


def _kernel_modules() -> list[Path]:
    """The package's modules (under core/ and baselines/) whose source uses ``numba.njit``."""
    package = Path(os.path.abspath(__file__)).parent  # as numba names it (no symlinks resolved)
    modules = []
    for folder in _KERNEL_FOLDERS:
        for source in sorted((package / folder).glob("*.py")):
            text = source.read_text(encoding="utf-8")
            if "numba.njit" in text or re.search(r"from numba import[^\n]*\bnjit\b", text):
                modules.append(source)
    return modules


def _numba_cache_dir(folder: Path) -> Path | None:
    """Where numba caches the kernels of ``folder``'s modules; None where that cannot be told."""
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        # numba's UserProvidedCacheLocator: the folder's name and the SHA-1 of its path.
        path = str(folder)
        return Path(root) / f"{folder.name}_{hashlib.sha1(path.encode()).hexdigest()}"
    cache = folder / "__pycache__"
    if not os.access(cache if cache.exists() else folder, os.W_OK):
        return None  # numba caches elsewhere (a user-wide folder)
    return cache


def cold_cache(policies: Sequence[Any] = ()) -> bool:
    """True if numba has not cached a kernel module this run will use.

    Every module under ``core/`` that uses ``numba.njit`` (the env's kernels) and, for the
    D* Lite policy (an instance, or the method name ``"dstar_lite"``),
    ``baselines/dstar_lite.py`` (for ``pibt``, ``lacam`` and ``pibt_state``,
    ``baselines/pibt.py``; for ``cost_to_go`` and ``pibt_state``, ``baselines/teacher.py``; for
    ``astar`` and ``dstar_lite``, ``baselines/policies.py``; for ``prioritized`` and
    ``windowed``, ``baselines/prioritized.py``; for ``lacam`` and ``lacam_star``,
    ``baselines/lacam.py`` and ``baselines/classical.py``; for a ``dqn:`` method with
    ``shield=pibt``, ``baselines/shield.py`` and ``baselines/pibt.py``) need a
    ``{module}.*.nbi`` index in their cache
    folder (``__pycache__``, or under ``NUMBA_CACHE_DIR``); a module without one compiles on
    its first use. (Kernels compile lazily: a module no method calls is never compiled.)
    """
    names = {
        policy.partition("@")[0] if isinstance(policy, str) else type(policy).__name__
        for policy in policies
    }
    used = set()
    if names & {"dstar_lite", "DStarLitePolicy"}:
        used.add("dstar_lite")
    if names & {"astar", "dstar_lite", "AStarPolicy", "DStarLitePolicy"}:
        used.add("policies")  # their recovery's avoided cells
    if names & {"prioritized", "windowed", "PrioritizedPolicy", "WindowedPolicy"}:
        used.add("prioritized")  # the space-time A*
    pibt_users = {"pibt", "lacam", "lacam_star", "pibt_state"}
    if names & (pibt_users | {"PIBTPolicy", "LaCAMPolicy", "LaCAMStarPolicy", "PIBTStatePolicy"}):
        used.add("pibt")  # LaCAM's configuration generator is the compiled PIBT step
    if names & {"cost_to_go", "pibt_state", "CostToGoPolicy", "PIBTStatePolicy"}:
        used.add("teacher")
    if names & {"lacam", "lacam_star", "LaCAMPolicy", "LaCAMStarPolicy"}:
        used.add("lacam")  # its checks for robots that stay on their goals
        used.add("classical")  # the compiled classical LaCAM (on_goal="nothing")
    if any(_shielded(policy) for policy in policies):
        used |= {"shield", "pibt"}
    for module in _kernel_modules():
        if module.parent.name == "baselines" and module.stem not in used:
            continue
        cache = _numba_cache_dir(module.parent)
        if cache is None:
            continue
        if not cache.is_dir() or not any(cache.glob(f"{module.stem}.*.nbi")):
            return True
    return False


def _shielded(policy: Any) -> bool:
    """A ``dqn:`` method (its spec or its policy) played behind the PIBT collision shield."""
    if isinstance(policy, str):
        options = policy.partition("@")[2]
        return policy.startswith("dqn:") and "shield=pibt" in options.replace(" ", "")
    return getattr(policy, "shield", "none") != "none"


def _announce_compilation(policies: Sequence[Any] = ()) -> None:
    """Say once, on stderr, that the first run compiles the kernels."""
    global _notice_shown
    if not _notice_shown and cold_cache(policies):
        print(COLD_CACHE_NOTICE, file=sys.stderr, flush=True)
    _notice_shown = True


def _load_methods(specs: Sequence[str]) -> dict[str, Any]:
    """``{spec: policy}``; ``package.module:Class`` is looked for in the current folder too."""
    if any(":" in spec for spec in specs) and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    return {spec: load_method(spec) for spec in specs}


def _env_id(args: argparse.Namespace, policies: Mapping[str, Any] | None = None) -> str:
    """The env id of a command: ``--env`` (or the positional id), else the one the loaded
    ``dqn:`` checkpoints among ``policies`` (spec to policy) were trained on, whose overrides
    then join ``--set`` (the user's ``--set`` wins)."""
    env_id = args.env
    positional = getattr(args, "env_id", None)
    if positional is not None:
        if env_id is not None and env_id != positional:
            raise ValueError(f"two env ids, {positional!r} and --env {env_id!r}: give one")
        env_id = positional
    if env_id is None:
        env_id, overrides = _checkpoint_env(policies or {})
        given = dict(args.set or [])
        args.set = [*({**overrides, **given}).items()]
        from mrpp_bench.agents.checkpoint import set_flag

        shown = "".join(f" {set_flag(k, v)}" for k, v in overrides.items() if k not in given)
        print(f"env: {env_id}{shown} (the checkpoint's)", file=sys.stderr)
    check_env_id(env_id)
    return env_id


def _checkpoint_env(policies: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """The env id and overrides the checkpoint policies (``DQNPolicy``: ``signature`` and
    ``env_overrides``) among ``policies`` were trained on."""
    envs: dict[tuple[str, str], list[str]] = {}
    for spec, policy in policies.items():
        if hasattr(policy, "env_overrides") and hasattr(policy, "signature"):
            key = (policy.signature.env_id, json.dumps(policy.env_overrides, sort_keys=True))
            envs.setdefault(key, []).append(spec)
    if not envs:
        raise ValueError("no env id: give --env ID (`mrpp-bench envs` lists them)")
    if len(envs) > 1:
        listed = "; ".join(
            f"{env_id} {over} ({', '.join(specs)})" for (env_id, over), specs in envs.items()
        )
        raise ValueError(
            f"the checkpoints were trained on different envs ({listed}): give --env ID"
        )
    (env_id, overrides), _ = next(iter(envs.items()))
    return env_id, json.loads(overrides)


def _cmd_play(args: argparse.Namespace) -> int:
    from mrpp_bench.rollout import run_episode

    loaded = _load_methods([args.method])
    env_id = _env_id(args, loaded)
    policy = loaded[args.method]
    env = make(env_id, render_mode=args.render, **dict(args.set or []))

    every = 1 if args.every_step else args.every
    if every is not None and not args.render:
        raise ValueError("--every and --every-step show frames: add --render ansi")

    def show(trace: Any) -> None:
        # The last frame is printed after the episode: not twice.
        if every is not None and trace.length % every == 0 and env.agents:
            print(env.render())

    _announce_compilation([policy])
    result = run_episode(env, policy, args.seed, env_id, on_step=show)
    if args.render:
        print(env.render())
    episode = result.episode
    if episode.throughput is not None:  # lifelong: throughput and service, not first goals
        print(
            f"{env_id}  seed {args.seed}  method {args.method}  steps {episode.length}  "
            f"throughput {episode.throughput:.3f}  goals per robot {episode.goals_per_robot:.2f}"
            f"  service time {episode.service_time:.2f} (bound {episode.service_lb:.2f})  "
            f"collisions {episode.collisions_wall}/{episode.collisions_obstacle}/"
            f"{episode.collisions_robot} (wall/obstacle/robot)"
        )
        goals = {r: t.goals_reached for r, t in result.trace.robots.items()}
        print("goals reached: " + "  ".join(f"{r} {n}" for r, n in goals.items()))
        env.close()
        return 0
    print(
        f"{env_id}  seed {args.seed}  method {args.method}  steps {episode.length}  "
        f"success {episode.success}  makespan {episode.makespan}  "
        f"sum_of_costs {episode.sum_of_costs}  search_range {episode.search_range}"
    )
    print(format_robot_metrics(result.robots))
    env.close()
    return 0


def _parse_methods(text: str) -> list[str]:
    """Comma-separated methods; a part that reads ``key=value`` is one more option of the method
    before it (``dqn:x.pt@eps=0.05,shield=pibt``, ``lacam@max_iterations=1000,time_limit=5``)."""
    methods: list[str] = []
    for part in (m.strip() for m in text.split(",")):
        if not part:
            continue
        if _OPTION.match(part):
            if not methods or "@" not in methods[-1]:
                raise ValueError(
                    f"--methods: {part!r} reads as an option but follows no METHOD@option; "
                    "give options after their method, e.g. lacam@max_iterations=1000,time_limit=5"
                )
            methods[-1] += f",{part}"
        else:
            methods.append(part)
    if not methods:
        raise ValueError("--methods is empty: give e.g. --methods astar,dstar_lite")
    return methods


#: A ``key=value`` option (an identifier, then ``=``), as opposed to a method.
_OPTION = re.compile(r"^[A-Za-z_][A-Za-z_0-9]*\s*=")


def _require_writable(out: Path, what: str, given: str | Path | None = None) -> None:
    """Fail unless files can be made in folder ``out`` (created with its parents if missing).

    Every ancestor of ``out`` that exists must be a folder, and the nearest existing one must
    accept a new file: a file is made there and deleted (``os.access`` says yes to root even on
    ``/proc``). Messages name ``given``, the path as the user gave it (default: ``what`` and
    ``out``, as in "the training run into runs/x").
    """
    given = f"{what} {out}" if given is None else given
    folder = out
    # The nearest folder that exists is where the missing ones would be created.
    while not folder.exists() and not folder.is_symlink() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ValueError(
            f"cannot write {given}: {folder} exists and is not a folder; give a path "
            "whose folders are folders"
        )
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".mrpp-bench-probe-")
    except OSError as err:
        raise ValueError(
            f"cannot write {given}: the folder {folder} does not accept new files "
            f"({err.strerror}); give a path in a folder you can write to"
        ) from err
    os.close(fd)
    os.unlink(probe)


#: The suffix each command's output file needs, and what it holds.
OUTPUT_KINDS = {
    ".parquet": "a Parquet file",
    ".rrd": "a Rerun recording",
    ".png": "a PNG image",
    ".gif": "an animated GIF",
}


def _check_output_file(path: str, suffix: str | tuple[str, ...]) -> Path:
    """Fail before any episode runs if ``path`` is not a file that can be written with
    ``suffix`` (or one of them: the message names every one)."""
    out = Path(path)
    suffixes = (suffix,) if isinstance(suffix, str) else suffix
    endings = " or ".join(suffixes)
    if out.is_dir():
        raise ValueError(f"-o {path} is a folder: give a file name ending in {endings}")
    if out.suffix.lower() not in suffixes:
        if len(suffixes) == 1:
            kinds = OUTPUT_KINDS[suffixes[0]]
        else:
            kinds = " or ".join(f"{OUTPUT_KINDS[s]} ({s})" for s in suffixes)
        examples = " or ".join(f"-o {out.with_suffix(s).name}" for s in suffixes)
        raise ValueError(
            f"-o {path}: this command writes {kinds}; give a file name ending in {endings} "
            f"(e.g. {examples})"
        )
    _require_writable(out.parent, "into", given=f"-o {path}")
    return out


def _check_output_dir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--record-dir {out} is a file: recordings go into a folder")
    _require_writable(out, "recordings into", given=f"--record-dir {path}")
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


def _play_methods(args: argparse.Namespace, suffix: str | tuple[str, ...]):
    """Check the inputs and output path, then play the (env, seed) episode with every method."""
    loaded = _load_methods(_parse_methods(",".join(args.methods or ["astar,dstar_lite"])))
    env_id = _env_id(args, loaded)
    # Label each method by its name (``dqn:checkpoint.pt``, not the whole path) where unique.
    names = [getattr(policy, "name", spec) for spec, policy in loaded.items()]
    unique = len(set(names)) == len(names)
    policies = {
        (name if unique else spec): policy
        for name, (spec, policy) in zip(names, loaded.items(), strict=True)
    }
    out = _check_output_file(args.out, suffix)
    _require_record_extra()
    from mrpp_bench.experiments.runner import run_methods

    _announce_compilation(list(policies.values()))
    results = {}
    bar = _progress(len(policies), f"{len(policies)} methods on {env_id} seed {args.seed}")
    try:
        for label, policy in policies.items():  # one at a time: progress as each episode ends
            obstacles, played = run_methods(
                env_id, args.seed, {label: policy}, dict(args.set or [])
            )
            results.update(played)
            bar.update(1)
    finally:
        bar.close()
    traces = {method: r.trace for method, r in results.items()}
    return env_id, out, obstacles, results, traces


def _cmd_record(args: argparse.Namespace) -> int:
    gif = args.gif or Path(args.out).suffix.lower() == ".gif"
    if args.gif and Path(args.out).suffix.lower() != ".gif":
        name = Path(args.out).with_suffix(".gif").name
        raise ValueError(f"--gif writes an animated GIF: give -o NAME.gif (e.g. -o {name})")
    if not gif and (args.fps is not None or args.every is not None):
        raise ValueError("--fps and --every shape an animation: add --gif (or -o NAME.gif)")
    # Without --gif the suffix chooses: an unknown one is told both.
    suffix = ".gif" if args.gif else (".rrd", ".gif")
    env_id, out, obstacles, results, traces = _play_methods(args, suffix)
    if gif:
        from mrpp_bench.envs import make
        from mrpp_bench.recording.animation import write_animation

        on_goal = make(env_id, **dict(args.set or [])).config.on_goal
        write_animation(
            out,
            _title(env_id, dict(args.set or []), args.seed),
            obstacles,
            traces,
            on_goal,
            fps=args.fps or 5,
            every=args.every or 1,
        )
    else:
        from mrpp_bench.recording.rerun_recording import write_recording

        write_recording(out, env_id, args.seed, obstacles, traces)
    for method, result in results.items():
        e = result.episode
        if e.throughput is not None:  # lifelong: success and makespan say little
            print(
                f"{method:<12} throughput {e.throughput:.3f}  goals per robot "
                f"{e.goals_per_robot:.2f}  service time {e.service_time:.2f} (bound "
                f"{e.service_lb:.2f})  search_range {e.search_range}"
            )
            continue
        print(
            f"{method:<12} success {e.success}  search_range {e.search_range}  "
            f"makespan {e.makespan}  sum_of_costs {e.sum_of_costs}"
        )
    print(f"wrote {out}" + ("" if gif else f"  (open it with: rerun {out})"))
    return 0


def _cmd_figure(args: argparse.Namespace) -> int:
    env_id, out, obstacles, _, traces = _play_methods(args, ".png")
    from mrpp_bench.recording.figures import draw_figure

    draw_figure(out, _title(env_id, dict(args.set or []), args.seed), obstacles, traces)
    print(f"wrote {out}")
    return 0


def _progress(total: int, what: str) -> Any:
    """Progress of ``total`` episodes: a tqdm bar (episodes, rate, time left) on a terminal,
    ``_EpisodeLines`` in a log."""
    if not sys.stderr.isatty():  # a log (nohup, a job): a line every few seconds
        return _EpisodeLines(total, what)
    from tqdm import tqdm

    return tqdm(total=total, desc=what, unit="ep")


def _cmd_eval(args: argparse.Namespace) -> int:
    from mrpp_bench.experiments.runner import run_episodes, summarize, write_parquet

    loaded = _load_methods([args.method])
    env_id = _env_id(args, loaded)
    policy = loaded[args.method]
    args.seed = _evaluation_seed(args, policy)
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
        return _progress(len(seeds), f"{args.method} on {env_id}")

    _announce_compilation([policy])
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
    # Files first: a reader that goes away (`| head -1`) must not cost the results.
    path = write_parquet(table, args.out) if args.out is not None else None
    last = args.seed + args.episodes - 1
    config_hash = table["config_hash"][0].as_py()
    print(
        f"{env_id}  method {args.method}  episodes {args.episodes}  seeds {args.seed}..{last}  "
        f"config {config_hash}"
    )
    clustered = {
        "episode": "robot rows clustered by episode",
        "map": "clustered by map",
        "none": "robot rows taken as independent",
    }[args.cluster]
    print(f"{'metric':<24}{'n':>6}{'mean':>10}  95% interval (rates: Wilson; {clustered})")
    lifelong = "throughput" in table.column_names and table["throughput"].null_count < len(table)
    robot_columns = LIFELONG_ROBOT_COLUMNS if lifelong else ROBOT_COLUMNS
    columns = LIFELONG_COLUMNS if lifelong else EPISODE_COLUMNS
    for row in summarize(table, robot_columns, columns, cluster=args.cluster):
        print(f"{row.name:<24}{row.n:>6}{row.mean:>10.3f}  {row.interval(3)}")
    if path is not None:
        print(f"wrote {table.num_rows} robot rows to {path}")
    if args.record_first:
        count = min(args.record_first, args.episodes)
        print(f"recorded the first {count} episodes in {args.record_dir}")
    return 0


class _EpisodeLines:
    """Progress without a terminal: one line on stderr every ``every_s`` seconds (and at the
    end): episodes done, rate, time left."""

    def __init__(self, total: int, what: str, every_s: float = 5.0) -> None:
        self.total, self.what, self.every_s = total, what, every_s
        self.done = 0
        self.began = self.last = time.perf_counter()

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if now - self.last >= self.every_s or self.done == self.total:
            self.last = now
            rate = self.done / max(now - self.began, 1e-9)
            left = (self.total - self.done) / rate if rate else float("inf")
            print(
                f"{self.what}: {self.done}/{self.total} episodes, {rate:.2f} ep/s, "
                f"about {left:.0f} s left",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        pass


def _evaluation_seed(args: argparse.Namespace, policy: Any) -> int:
    """The first seed of ``eval``: the given one, or for a learned method with a seed split
    (``dqn:``) its first held-out seed; seeds its training or selection used are refused
    unless ``--allow-training-seeds``."""
    split = getattr(policy, "seed_split", None)
    if split is None:
        return 0 if args.seed is None else args.seed
    seed = split.held_out if args.seed is None else args.seed
    clash = split.overlap(range(seed, seed + args.episodes))
    if clash is not None and not args.allow_training_seeds:
        part, seeds = clash
        raise ValueError(
            f"seeds {seeds.start}..{seeds.stop - 1} are {args.method}'s {part} seeds (training "
            f"{split.training.start}..{split.training.stop - 1}, validation "
            f"{split.validation.start}..{split.validation.stop - 1}): evaluate on held-out "
            f"seeds, from --seed {split.held_out} (the default for this checkpoint), or pass "
            "--allow-training-seeds to score it where it learned"
        )
    return seed


def _add_env_and_seed(
    cmd: argparse.ArgumentParser,
    required: bool = True,
    seed_default: int | None = 0,
    seed_help: str = "reset seed, >= 0 (default 0)",
) -> None:
    cmd.add_argument(
        "--env",
        required=required,
        help="a registered id, e.g. mrpp/PaperStatic-v0 (default for a dqn: checkpoint: the id "
        "and overrides it was trained on)",
    )
    cmd.add_argument("--seed", type=_seed, default=seed_default, help=seed_help)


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
    play.add_argument(
        "--every",
        type=_positive,
        default=None,
        metavar="N",
        help="render every N-th step (and the last); --every 1 is --every-step",
    )
    _add_set(play)
    play.set_defaults(func=_cmd_play)

    ev = sub.add_parser("eval", help=COMMANDS["eval"], description=COMMANDS["eval"])
    _add_env_and_seed(
        ev,
        required=False,
        seed_default=None,
        seed_help="first reset seed, >= 0 (default 0; for a dqn: checkpoint its first held-out "
        "seed, e.g. 2000000 for the shipped ones)",
    )
    ev.add_argument("--method", required=True, help=METHOD_HELP)
    ev.add_argument(
        "--allow-training-seeds",
        action="store_true",
        help="let a dqn: checkpoint be scored on seeds its training or selection used "
        "(refused by default)",
    )
    ev.add_argument("--episodes", type=_positive, default=100, help="episodes, >= 1 (default 100)")
    ev.add_argument(
        "-o",
        "--out",
        "--output",
        dest="out",
        default=None,
        help="write per-robot rows to this Parquet file (.parquet)",
    )
    _add_set(ev)
    ev.add_argument(
        "--record-first",
        type=_seed,
        default=0,
        metavar="K",
        help="record the first K episodes (needs --record-dir)",
    )
    ev.add_argument("--record-dir", default=None, metavar="DIR", help="folder for the recordings")
    ev.add_argument(
        "--cluster",
        choices=("episode", "map", "none"),
        default="episode",
        help="intervals of robot-level metrics clustered by episode (default: the robots of an "
        "episode share its map and traffic), by map, or none (robots as independent draws)",
    )
    ev.set_defaults(func=_cmd_eval)

    for name, suffix, func in (("record", ".rrd", _cmd_record), ("figure", ".png", _cmd_figure)):
        cmd = sub.add_parser(name, help=COMMANDS[name], description=COMMANDS[name])
        _add_env_and_seed(cmd, required=False)
        cmd.add_argument(
            "--methods",
            "--method",
            dest="methods",
            action="append",
            default=None,
            help=f"comma-separated, from {METHOD_HELP} (default astar,dstar_lite); repeatable: "
            "--method pibt --method windowed records both",
        )
        cmd.add_argument(
            "-o",
            "--out",
            "--output",
            dest="out",
            required=True,
            help="output file (.rrd, or .gif for an animation)"
            if name == "record"
            else f"output file ({suffix})",
        )
        _add_set(cmd)
        cmd.set_defaults(func=func)
        if name == "record":
            cmd.add_argument(
                "--gif",
                action="store_true",
                help="write an animated GIF (methods side by side, with a legend) instead of a "
                "Rerun recording; also chosen by -o NAME.gif",
            )
            cmd.add_argument(
                "--fps", type=_int_at_least(1), default=None, help="GIF frames per second (5)"
            )
            cmd.add_argument(
                "--every",
                type=_int_at_least(1),
                default=None,
                metavar="N",
                help="GIF: one frame every N steps (1)",
            )

    tr = sub.add_parser("train", help=COMMANDS["train"], description=COMMANDS["train"])
    tr.add_argument("config", metavar="CONFIG.toml", help="a training config (experiments/train/)")
    tr.add_argument(
        "--out", default=None, help="output folder (default runs/<config name>-seed<seed>)"
    )
    tr.add_argument("--resume", action="store_true", help="continue from OUT/resume.pt")
    tr.add_argument("--seed", type=_seed, default=None, help="replace the config's seed")
    tr.set_defaults(func=_cmd_train)

    sl = sub.add_parser("select", help=COMMANDS["select"], description=COMMANDS["select"])
    sl.add_argument("run", metavar="RUN_DIR", help="a training run's folder (train --out)")
    sl.add_argument(
        "--average",
        type=_positive,
        default=None,
        help="snapshots in each mean (default: the run's average_last)",
    )
    sl.add_argument(
        "--episodes", type=_positive, default=500, help="validation episodes a point (default 500)"
    )
    sl.add_argument(
        "--seed", type=_seed, default=None, help="first episode seed (default: the run's eval_seed)"
    )
    sl.add_argument(
        "--last", type=_positive, default=None, help="score only the last N points (default all)"
    )
    sl.add_argument(
        "--epsilon",
        type=float,
        default=None,
        help="exploration while playing (default: the run's eval_epsilon; 0 greedy)",
    )
    sl.add_argument("--out", default=None, help="the chosen network (default RUN_DIR/selected.pt)")
    sl.set_defaults(func=_cmd_select)

    sw = sub.add_parser("sweep", help=COMMANDS["sweep"], description=COMMANDS["sweep"])
    sw.add_argument("file", metavar="FILE.toml", help="an experiment file (experiments/)")
    sw.add_argument(
        "--size", choices=("quick", "paper", "full"), default="quick", help="(default quick)"
    )
    sw.add_argument("--out", default=None, help="results folder (default: the file's output_dir)")
    sw.add_argument("--backend", choices=("local", "ray"), default="local", help="(default local)")
    sw.add_argument(
        "--workers",
        type=_positive,
        default=None,
        help="worker processes (local) or CPUs of a local Ray runtime (default: all cores)",
    )
    sw.add_argument("--resume", action="store_true", help="finish the sweep in --out")
    sw.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="join this Ray cluster (default: RAY_ADDRESS, else a local runtime)",
    )
    sw.add_argument("--no-record", action="store_true", help="skip the recordings")
    sw.add_argument("--no-report", action="store_true", help="skip the report")
    sw.set_defaults(func=_cmd_sweep)

    rp = sub.add_parser("report", help=COMMANDS["report"], description=COMMANDS["report"])
    rp.add_argument("dir", metavar="DIR", help="a sweep's results folder")
    rp.set_defaults(func=_cmd_report)

    ma = sub.add_parser("movingai", help=COMMANDS["movingai"], description=COMMANDS["movingai"])
    ma.add_argument("folder", metavar="DIR", help="a folder of MovingAI .map and .scen files")
    ma.add_argument(
        "--solvers",
        default="lacam",
        help="comma-separated: lacam, pibt, lacam_star, pymapf_lacam, pymapf_pibt, cbs, lns "
        "(default lacam)",
    )
    ma.add_argument("--step", type=_positive, default=10, help="agents added per instance (10)")
    ma.add_argument(
        "--max-agents", type=_positive, default=None, help="stop the ramp here (default: all)"
    )
    ma.add_argument(
        "--time-limit", type=float, default=30.0, help="seconds per instance (default 30)"
    )
    ma.add_argument("--out", default="runs/movingai", help="results folder (runs/movingai)")
    ma.add_argument("--backend", choices=("local", "ray"), default="local", help="(default local)")
    ma.add_argument(
        "--workers", type=_positive, default=1, help="processes or Ray CPUs (default 1)"
    )
    ma.add_argument("--resume", action="store_true", help="finish the benchmark in --out")
    ma.add_argument("--ray-address", default=None, metavar="ADDRESS", help="join a Ray cluster")
    ma.set_defaults(func=_cmd_movingai)
    return parser


def _cmd_movingai(args: argparse.Namespace) -> int:
    from mrpp_bench.experiments.movingai import benchmark

    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    command = "mrpp-bench " + " ".join(sys.argv[1:]) if sys.argv[1:] else ""
    _announce_compilation(["lacam"])
    try:
        out = benchmark(
            args.folder,
            args.out,
            solvers=solvers,
            step=args.step,
            max_agents=args.max_agents,
            time_limit=args.time_limit,
            workers=args.workers,
            backend=args.backend,
            resume=args.resume,
            ray_address=args.ray_address,
            progress=lambda line: print(f"movingai: {line}", flush=True),
            command=command,
        )
    except KeyboardInterrupt:
        print(
            f"\nmrpp-bench: interrupted; finished tasks are kept: finish with the same command "
            f"and --resume (--out {args.out})",
            file=sys.stderr,
        )
        return 130
    print(f"results {out}/results.csv\nsummary {out}/summary.md\nreadme  {out}/README.md")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from mrpp_bench.experiments.spec import load_experiment
    from mrpp_bench.experiments.sweep import sweep

    experiment = load_experiment(args.file)
    experiment.size(args.size)  # a size the file lacks fails before anything else
    if any(":" in spec for _, spec in experiment.methods) and os.getcwd() not in sys.path:
        # package.module:Class from the current folder, as the other commands (and the
        # spawned workers, which inherit sys.path) find it.
        sys.path.insert(0, os.getcwd())
    record = not args.no_record and experiment.record_episodes > 0
    if record:
        _require_record_extra()
    _announce_compilation([spec for _, spec in experiment.methods])
    try:
        outcome = sweep(
            experiment,
            size=args.size,
            out=args.out,
            backend=args.backend,
            workers=args.workers,
            resume=args.resume,
            ray_address=args.ray_address,
            record=record,
        )
    except KeyboardInterrupt:
        out = args.out or experiment.output_dir
        print(
            f"\nmrpp-bench: interrupted; finished chunks are kept: finish with "
            f"mrpp-bench sweep {args.file} --size {args.size} --out {out} --resume",
            file=sys.stderr,
        )
        return 130
    print(
        f"{outcome.chunks_run} chunks played, {outcome.chunks_reused} already there, "
        f"{outcome.chunks_total} in all ({outcome.episodes} episodes); "
        f"{outcome.wall_s:.1f} s; results in {outcome.out}"
    )
    for path in outcome.recordings:
        print(f"recording {path}  (open it with: rerun {path})")
    if not args.no_report:
        _print_report(outcome.out)
    return 0


def _print_report(out: Path) -> None:
    from mrpp_bench.experiments.report import write_report

    path = write_report(out)
    print(f"report {path}")
    for png in sorted((path.parent / "figures").glob("*.png")):
        print(f"figure {png}")


def _cmd_report(args: argparse.Namespace) -> int:
    _require_record_extra()
    _print_report(Path(args.dir))
    return 0


def _missing_learn_extra(command: str, err: ImportError) -> ValueError:
    return ValueError(
        f'{command} needs the learn extra ({err.name} is missing): pip install "mrpp-bench[learn]"'
    )


def _cmd_train(args: argparse.Namespace) -> int:
    try:
        from mrpp_bench.agents.config import load_train_config
        from mrpp_bench.agents.dqn import train
    except ImportError as err:
        raise _missing_learn_extra("train", err) from err
    from tqdm import tqdm

    config = load_train_config(args.config)
    if args.seed is not None:
        config = config.replace_train(seed=args.seed)
    check_env_id(config.env_id)
    out = Path(args.out or f"runs/{Path(args.config).stem}-seed{config.train.seed}")
    _require_writable(out, "the training run into")
    bar = tqdm(
        total=config.train.total_frames,
        unit="frame",
        desc=Path(args.config).stem,
        mininterval=2.0,
        disable=None,  # no bar when the output is not a terminal (logs stay short)
    )

    reached = {"frames": 0}  # for the interrupt message (a bar off a terminal counts nothing)

    def progress(status: dict[str, float]) -> None:
        reached["frames"] = int(status["frames"])
        bar.set_postfix(
            eps=f"{status['epsilon']:.3f}",
            goal=f"{status['goal_rate']:.2f}",
            fps=f"{status['fps']:.0f}",
            refresh=False,
        )
        bar.update(int(status["frames"]) - bar.n)

    if config.train.demo_frames and not args.resume:
        # The bar counts learner frames: say what comes before the first of them.
        print(
            f"demonstrations first: {config.train.demo_frames} frames of the "
            f"{config.train.expert} teacher, then {config.train.pretrain_updates} pre-training "
            "updates (minutes, before the bar moves)",
            file=sys.stderr,
        )
    with _InterruptGuard() as guard:
        try:
            result = train(config, out, resume=args.resume, on_progress=progress)
        except BaseException:
            if guard.received is None:
                raise
            interrupted = True
        else:
            interrupted = False
    if interrupted:
        bar.close()
        from mrpp_bench.agents.dqn import RESUME_FILE

        # Before the first checkpoint there is nothing to resume: start again.
        again = f"mrpp-bench train {args.config} --out {out}"
        if (out / RESUME_FILE).is_file():
            again += " --resume"
        if args.seed is not None:
            again += f" --seed {args.seed}"
        print(
            f"\nmrpp-bench: training interrupted at frame {reached['frames']}; "
            f"{_last_checkpoint(out)}; "
            f"continue with: {again}",
            file=sys.stderr,
        )
        return 130
    bar.close()
    for row in result.evaluations[-3:]:
        print(
            f"frame {row['frame']}: greedy reached {row['reached']:.3f}, success "
            f"{row['success']:.3f}, path ratio (arrived) {row['path_ratio_arrived']:.3f}"
        )
    try:
        from mrpp_bench.recording.figures import draw_learning_curves
    except ImportError:
        print("(learning curves need the record extra: pip install 'mrpp-bench[record]')")
    else:
        draw_learning_curves(out / "curves.png", out, title=_title(config.env_id, config.env))
        print(f"wrote {out / 'curves.png'}")
    from mrpp_bench.agents.dqn import BEST_FILE, CHECKPOINT_FILE

    best = out / BEST_FILE
    if best.is_file():  # the network validation chose, not merely the last
        chosen = f"best checkpoint (by validation) {best}; the last is {out / CHECKPOINT_FILE}"
    else:
        chosen = f"checkpoint {out / CHECKPOINT_FILE}"
        best = out / CHECKPOINT_FILE
    print(
        f"{result.frames} frames in {result.wall_s / 60:.1f} min; {chosen} "
        f"(use it as --method dqn:{best})"
    )
    return 0


def _title(env_id: str, overrides: dict[str, Any] | None, seed: int | None = None) -> str:
    """A figure's title: the env id, its overrides (a figure of a changed env says so), seed."""
    parts = [env_id, *(f"{k}={v!r}" for k, v in (overrides or {}).items())]
    if seed is not None:
        parts.append(f"seed {seed}")
    return "  ".join(parts)


def _last_checkpoint(out: Path) -> str:
    """Where a stopped training run can go on from, for the interrupt message."""
    from mrpp_bench.agents.dqn import CHECKPOINT_FILE, EVAL_LOG, RESUME_FILE

    if not (out / RESUME_FILE).is_file():
        return "no checkpoint yet (the first is written at the first evaluation)"
    frame = "?"
    log = out / EVAL_LOG
    if log.is_file():
        lines = log.read_text(encoding="utf-8").strip().splitlines()
        if len(lines) > 1:
            header, last = lines[0].split(","), lines[-1].split(",")
            if "frame" in header:
                frame = last[header.index("frame")]
    return f"last checkpoint {out / CHECKPOINT_FILE} at frame {frame}"


def _cmd_select(args: argparse.Namespace) -> int:
    try:
        from mrpp_bench.agents.selection import reselect, selection_target
    except ImportError as err:
        raise _missing_learn_extra("select", err) from err
    run = Path(args.run)
    if not run.is_dir():
        raise ValueError(
            f"run folder {run} does not exist: give the --out folder of a training run"
        )
    target = selection_target(run, args.out)
    _require_writable(target.parent, "the selected checkpoint into")
    header = ("frame", "averaged", "reached", "success", "path ratio", "score")
    print(
        " ".join(
            f"{name:>{width}}" for name, width in zip(header, (9, 8, 8, 8, 10, 7), strict=True)
        )
    )

    def show(row: dict[str, Any]) -> None:
        print(
            f"{row['frame']:>9} {row['averaged']:>8} {row['reached']:>8.4f} {row['success']:>8.3f}"
            f" {row['path_ratio_arrived']:>10.3f} {row['score']:>7.4f}",
            flush=True,  # one row a minute or so at 500 episodes: show each as it comes
        )

    scored = []
    with _InterruptGuard() as guard:
        try:
            selection = reselect(
                run,
                average=args.average,
                episodes=args.episodes,
                seed=args.seed,
                last=args.last,
                epsilon=args.epsilon,
                out=target,
                on_row=lambda row: (scored.append(row), show(row)),
            )
        except BaseException:
            if guard.received is None:
                raise
            selection = None
    if selection is None:
        print(
            f"\nmrpp-bench: select interrupted after scoring {len(scored)} point(s); nothing "
            f"was written ({target} is as it was): run the same command again",
            file=sys.stderr,
        )
        return 130
    best = selection.best
    parts = "one snapshot" if best["averaged"] == 1 else f"mean of {best['averaged']} snapshots"
    print(
        f"best: frame {best['frame']} ({parts}), reached "
        f"{best['reached']:.4f} at path ratio {best['path_ratio_arrived']:.3f}; wrote "
        f"{selection.out} (use it as --method dqn:{selection.out}) and "
        f"{selection.out.with_suffix('.csv')}"
    )
    return 0


class _InterruptGuard:
    """SIGINT and SIGTERM raise ``KeyboardInterrupt`` and are remembered (``received``).

    Libraries can turn a ``KeyboardInterrupt`` raised deep inside them into another error
    (tensordict's module context does: a ``RuntimeError``); with the signal remembered, a
    command knows that whatever ended it was the interrupt.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        self.received = signum
        raise KeyboardInterrupt

    def __enter__(self) -> _InterruptGuard:
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: Any) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (130 when interrupted by Ctrl-C or
    SIGTERM)."""
    import contextlib
    import threading

    in_main_thread = threading.current_thread() is threading.main_thread()
    # Signals can only be handled in the main thread (main() called from another one keeps
    # Python's defaults).
    guard = _InterruptGuard() if in_main_thread else None
    with guard if guard is not None else contextlib.nullcontext():
        try:
            args = build_parser().parse_args(argv)
            status = int(args.func(args))
            sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
            return status
        except Exception as err:
            if guard is not None and guard.received is not None:
                # A library turned the interrupt into another error (tensordict does).
                print("\nmrpp-bench: interrupted", file=sys.stderr)
                return 130
            return _error_status(err)
        except KeyboardInterrupt:
            print("\nmrpp-bench: interrupted", file=sys.stderr)
            return 130


def _error_status(err: Exception) -> int:
    """One line for a user's mistake (exit 2) or a closed pipe (1); anything else re-raised."""
    if isinstance(err, BrokenPipeError):
        # The reader went away (`mrpp-bench envs | head -1`): stop quietly. Python's "Note on
        # SIGPIPE": point stdout at devnull so that the final flush at exit cannot fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    if isinstance(err, ValueError | KeyError | OSError | PolicyError):
        # Bad input (ids, configs, files, methods): one line that says what is wrong. A
        # KeyError's str() is the repr of its message: print the message itself.
        message = err.args[0] if isinstance(err, KeyError) and len(err.args) == 1 else err
        print(f"mrpp-bench: error: {message}", file=sys.stderr)
        return 2
    raise err


if __name__ == "__main__":
    sys.exit(main())
