"""Run methods on episodes and collect the metric rows; write them to Parquet.

``run_episode`` (from ``mrpp_bench.rollout``, where playing lives) plays one seeded episode
with a policy and returns typed rows; ``run_episodes``
plays many (seed, seed+1, ...) and returns a pyarrow table of per-robot rows with the episode
columns alongside, the resolved config in its schema metadata; ``write_parquet`` writes it
atomically. ``load_method`` turns a method name or ``package.module:Class`` into a policy.
"""

from __future__ import annotations

import ast
import difflib
import functools
import importlib
import inspect
import json
import subprocess
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

import mrpp_bench
from mrpp_bench.baselines.policies import POLICIES, make_policy
from mrpp_bench.core.files import atomic_output
from mrpp_bench.envs.registration import make
from mrpp_bench.experiments.stats import Estimate

# Playing episodes lives in mrpp_bench.rollout (below agents and experiments, which both use
# it); its names stay importable from here.
from mrpp_bench.rollout import (  # noqa: F401
    LOCKSTEP_EPISODES,
    EpisodePlay,
    EpisodeResult,
    PolicyCrash,
    PolicyError,
    check_policy,
    play_lockstep,
    play_seeded,
    plays_in_lockstep,
    run_episode,
)

#: Suffix of a summary row taken over the robots that reached their goal only.
ARRIVED = " (arrived)"
#: Schema metadata keys of a results file; each value is JSON.
METADATA_KEYS = (
    "env_id",
    "method",
    "config",
    "config_hash",
    "overrides",
    "version",
    "git_commit",
    "git_dirty",
)


def _method_options(name: str, text: str) -> dict[str, Any]:
    """``key=value,key=value`` of a ``NAME@...`` method spec, values read as Python literals."""
    options: dict[str, Any] = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        if not sep or not key.strip().isidentifier():
            raise ValueError(
                f"method {name}@{text}: options are key=value pairs separated by commas, "
                f"e.g. {name}@time_limit=5"
            )
        try:
            options[key.strip()] = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError):
            options[key.strip()] = value.strip()
    return options


def _parameters(cls: type) -> str:
    """The keyword parameters of a method class, for messages."""
    names = [
        p.name
        for p in inspect.signature(cls.__init__).parameters.values()
        if p.name != "self" and p.kind is p.POSITIONAL_OR_KEYWORD
    ]
    return ", ".join(names)


def load_method(spec: str) -> Any:
    """A new policy for ``spec``: a method name (``astar`` ...; ``NAME@key=value,...`` sets its
    options, e.g. ``lacam@max_iterations=1000`` or ``prioritized@heuristic='distance'``),
    ``dqn:PATH`` (a checkpoint of
    ``mrpp-bench train``; ``dqn:PATH@eps=0.05`` acts with seeded epsilon 0.05) or
    ``package.module:Class``.

    ``package.module:Class`` imports the module and calls ``Class()`` with no arguments; the
    class should subclass ``mrpp_bench.baselines.base.Policy`` (any class with ``act`` works).

    Raises:
        ValueError: for an unknown name (naming the closest ones), a module that is not found,
            or a missing attribute.
        PolicyError: if the object is not a class, cannot be made with no arguments, or has no
            ``act``.
    """
    if spec == "dqn" or spec.startswith("dqn:"):
        try:
            from mrpp_bench.agents.policy import parse_dqn_method
        except ImportError as err:
            raise ValueError(
                f"method {spec!r} needs the learn extra ({err.name} is missing): "
                'pip install "mrpp-bench[learn]"'
            ) from err
        return parse_dqn_method(spec)
    if ":" not in spec:
        spec, _, option_text = spec.partition("@")
        options = _method_options(spec, option_text) if option_text else {}
        if spec not in POLICIES:
            close = difflib.get_close_matches(spec, list(POLICIES), n=2, cutoff=0.5)
            hint = f"did you mean {' or '.join(close)}? " if close else ""
            raise ValueError(
                f"unknown method {spec!r}; {hint}the methods are {', '.join(POLICIES)}, or give "
                "your own policy class as package.module:Class"
            )
        takes = _parameters(POLICIES[spec])
        known = [name.strip() for name in takes.split(",")] if takes else []
        free = any(  # a class that takes **options checks them itself
            p.kind is p.VAR_KEYWORD
            for p in inspect.signature(POLICIES[spec].__init__).parameters.values()
        )
        unknown = [] if free else [key for key in options if key not in known]
        if unknown:
            close = difflib.get_close_matches(unknown[0], known, n=1)
            dqn = " (a dqn: method's option)" if unknown[0] in ("eps", "shield") else ""
            hint = f" (did you mean {close[0]}?)" if close else dqn
            raise ValueError(
                f"method {spec}@{option_text}: {spec} has no option {unknown[0]!r}{hint}; "
                f"{spec} takes {takes or 'no options'}"
            )
        try:
            return make_policy(spec, **options)
        except TypeError as err:
            raise ValueError(
                f"method {spec}@{option_text}: {err}; {spec} takes {takes or 'no options'}"
            ) from err
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"method {spec!r}: give a policy class as package.module:Class")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name is not None and not (
            module_name == err.name or module_name.startswith(err.name + ".")
        ):
            raise ValueError(f"method {spec!r}: importing {module_name} failed: {err}") from err
        raise ValueError(
            f"method {spec!r}: no module named {module_name!r}; it must be importable (installed, "
            "or in the current folder or on PYTHONPATH)"
        ) from err
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"method {spec!r}: module {module_name} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not isinstance(obj, type):
        raise PolicyError(
            f"method {spec!r}: {attr} is a {type(obj).__name__}, not a class; give a policy "
            "class (a subclass of mrpp_bench.baselines.base.Policy)"
        )
    try:
        policy = obj()
    except TypeError as err:
        raise PolicyError(
            f"method {spec!r}: {attr}() cannot be made with no arguments ({err}); give its "
            "parameters defaults"
        ) from err
    if not callable(getattr(policy, "act", None)):
        raise PolicyError(
            f"method {spec!r}: {attr} is not a policy: it has no act(observations, infos) "
            "method; subclass mrpp_bench.baselines.base.Policy and implement act"
        )
    return policy


def check_episodes(episodes: int, seed: int, record_first: int = 0) -> None:
    """Raise ``ValueError`` unless ``episodes >= 1``, ``seed >= 0`` and ``record_first >= 0``."""
    for name, value, low in (
        ("episodes", episodes, 1),
        ("seed", seed, 0),
        ("record_first", record_first, 0),
    ):
        if not isinstance(value, int) or isinstance(value, bool) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")


def _git(package: Path, *args: str) -> str | None:
    """``git args`` run in ``package``'s checkout; None when it is not one (or no git, or no
    commit yet)."""
    package = package.resolve()
    try:
        done = subprocess.run(
            ["git", "rev-parse", "--show-toplevel"],
            cwd=package,
            capture_output=True,
            text=True,
            check=True,
            timeout=30,
        )
    except FileNotFoundError:  # git is not installed
        return None
    except subprocess.CalledProcessError:  # not a git repository
        return None
    top = done.stdout.strip()
    if Path(top).resolve() / package.name != package:
        return None  # a git repository around an installed copy, not this package's checkout
    try:
        done = subprocess.run(
            ["git", *args], cwd=top, capture_output=True, text=True, check=True, timeout=30
        )
    except subprocess.CalledProcessError:  # e.g. a repository without a commit yet
        return None
    return done.stdout


def _package_folder() -> Path:
    return Path(mrpp_bench.__file__).resolve().parent


def git_commit(package: Path | None = None) -> str | None:
    """The git commit of the checkout this package runs from; None when it is not one.

    None when git is not installed or the package does not lie in a git checkout of
    mrpp-bench (an installed wheel, a checkout of another project around the environment).
    ``package`` is the package folder (default: this package's).
    """
    out = _git(package or _package_folder(), "rev-parse", "HEAD")
    return None if out is None else out.strip()


def git_dirty(package: Path | None = None) -> bool | None:
    """True if that checkout has local changes to tracked files (``git status --porcelain
    --untracked-files=no`` is not empty), False if not, None where ``git_commit`` is None."""
    out = _git(package or _package_folder(), "status", "--porcelain", "--untracked-files=no")
    return None if out is None else bool(out.strip())


def results_metadata(
    env: Any, env_id: str, method: str, overrides: Mapping[str, Any] | None
) -> dict[str, Any]:
    """What a results file records about its settings (see ``METADATA_KEYS``)."""
    config = env.unwrapped.config
    return {
        "env_id": env_id,
        "method": method,
        "config": json.loads(config.to_json()),
        "config_hash": config.config_hash(),
        "overrides": dict(overrides or {}),
        "version": mrpp_bench.__version__,
        "git_commit": git_commit(),
        "git_dirty": git_dirty(),
    }


def read_metadata(path_or_table: str | Path | pa.Table) -> dict[str, Any]:
    """The settings a results file (or table) records, decoded (``METADATA_KEYS``)."""
    if isinstance(path_or_table, pa.Table):
        raw = path_or_table.schema.metadata or {}
    else:
        raw = pq.read_schema(path_or_table).metadata or {}
    return {
        key.decode()[len("mrpp_bench.") :]: json.loads(value)
        for key, value in raw.items()
        if key.startswith(b"mrpp_bench.")
    }


def run_episodes(
    env_id: str,
    method: str,
    episodes: int,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[Iterable[int]], Any] | None = None,
    policy: Any | None = None,
    record_first: int = 0,
    on_recorded: Callable[[EpisodeResult, np.ndarray], None] | None = None,
) -> pa.Table:
    """Play ``episodes`` episodes with seeds ``seed .. seed+episodes-1``; per-robot rows.

    ``method`` is a method name or ``package.module:Class`` (``load_method``), unless ``policy``
    is given. ``progress(seeds)`` makes a progress bar (``update(n)``, ``close()``, as tqdm's)
    that moves as each episode ends. The first ``record_first`` episodes keep their moving
    obstacles and are handed, with the static map, to ``on_recorded`` (which writes recordings).
    A batched policy (``plays_in_lockstep``: a DQN) plays the episodes in lockstep
    (``play_lockstep``) when none is recorded.

    The table's schema metadata records the settings (``read_metadata``): env id, method, the
    resolved config, its hash (also the ``config_hash`` column), the overrides, the package
    version and git commit.

    Raises:
        ValueError: if ``episodes < 1``, ``seed < 0`` or ``record_first < 0``.
    """
    check_episodes(episodes, seed, record_first)
    env = make(env_id, **(overrides or {}))
    policy = policy if policy is not None else load_method(method)
    seeds: Iterable[int] = range(seed, seed + episodes)
    # A bar (tqdm-like: update, close) moved as each episode ends, whatever order they
    # are played in (in lockstep or stacked worlds they all start at once).
    bar = progress(seeds) if progress is not None else None
    rows: list[dict[str, Any]] = []
    recording = record_first > 0 and on_recorded is not None
    if recording:
        for k, s in enumerate(seeds):
            keep = k < record_first
            result = run_episode(env, policy, s, env_id=env_id, keep_world=keep)
            if keep:
                on_recorded(result, env.state()[0] > 0)
            rows.extend(result.rows())
            if bar is not None:
                bar.update(1)
    else:
        make_env = functools.partial(make, env_id, **(overrides or {}))

        def finished(_env: Any, result: EpisodeResult) -> EpisodeResult:
            if bar is not None:
                bar.update(1)
            return result

        for result in play_seeded(make_env, policy, seeds, env_id, env=env, finish=finished):
            rows.extend(result.rows())
    if bar is not None:
        bar.close()
    metadata = results_metadata(env, env_id, method, overrides)
    table = pa.Table.from_pylist(rows)
    encoded = {
        f"mrpp_bench.{key}".encode(): json.dumps(value, sort_keys=True, default=repr).encode()
        for key, value in metadata.items()
    }
    return table.replace_schema_metadata(encoded)


def run_methods(
    env_id: str,
    seed: int,
    methods: Sequence[str] | Mapping[str, Any],
    overrides: dict[str, Any] | None = None,
    options: Mapping[str, Any] | None = None,
    policy_seed: int | None = None,
) -> tuple[np.ndarray, dict[str, EpisodeResult]]:
    """The same (env id, seed) episode played by each method, world kept for recordings.

    Args:
        env_id: A registered id.
        seed: The reset seed.
        methods: Method names or ``package.module:Class`` (``load_method``), or
            ``{label: policy}``.
        overrides: Config overrides.
        options: Reset options (``{"map_seed": m}``).
        policy_seed: The seed handed to each ``policy.reset`` (default ``seed``).

    Returns:
        ``(static obstacles, {method: result})``.
    """
    if not isinstance(methods, Mapping):
        methods = {method: load_method(method) for method in methods}
    results = {}
    obstacles = None
    for method, policy in methods.items():
        env = make(env_id, **(overrides or {}))
        results[method] = run_episode(
            env, policy, seed, env_id, keep_world=True, options=options, policy_seed=policy_seed
        )
        obstacles = env.state()[0] > 0
    return obstacles, results


def write_parquet(table: pa.Table, path: str | Path) -> Path:
    """Write ``table`` to ``path`` atomically (a temporary file in the same folder, renamed).

    The schema metadata (the settings, see ``run_episodes``) is written with it.
    """
    with atomic_output(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


@dataclass(frozen=True)
class Summary:
    """One column's mean and 95% interval (``mrpp_bench.experiments.stats.Estimate``): a rate
    (a boolean column) with its Wilson interval, any other column mean ± 1.96 standard errors."""

    name: str
    estimate: Estimate

    @property
    def n(self) -> int:
        return self.estimate.n

    @property
    def mean(self) -> float:
        return self.estimate.mean

    @property
    def half_width(self) -> float:
        return self.estimate.half

    @property
    def rate(self) -> bool:
        return self.estimate.rate

    def interval(self, digits: int = 3) -> str:
        """``[low, high]`` for a rate, ``± half`` for a mean (``-`` where undefined)."""
        return self.estimate.interval(digits)


#: How ``summarize`` may cluster robot rows: by episode (the robots of one episode share its
#: map and traffic) or by map (``map_seed``, where runs share maps), or not at all.
CLUSTERS = ("episode", "map", "none")


def summarize(
    table: pa.Table,
    robot_columns: Sequence[str],
    episode_columns: Sequence[str],
    cluster: str = "none",
) -> list[Summary]:
    """Means with 95% intervals: robot columns over robots, episode columns over episodes.

    A robot column named with the suffix ``ARRIVED`` (``"path_length (arrived)"``) is taken
    over the robots that reached their goal only, and its summary keeps that name. With
    ``cluster="episode"`` (or ``"map"``) the intervals of robot columns are clustered by
    episode (or map), and with ``"map"`` those of episode columns by map too.

    Raises:
        ValueError: for a ``cluster`` other than ``CLUSTERS``.
    """
    if cluster not in CLUSTERS:
        raise ValueError(f"cluster={cluster!r} is not valid; choose one of {CLUSTERS}")
    out = []
    episodes = _episode_view(table)
    arrived = table.filter(pa.array([bool(v) for v in table["reached"].to_pylist()]))
    for source, columns, prefix in (
        (table, robot_columns, ""),
        (episodes, episode_columns, "episode_"),
    ):
        for name in columns:
            rows, column = source, name
            if prefix == "" and name.endswith(ARRIVED):
                rows, column = arrived, name[: -len(ARRIVED)]
            # Episode columns that share a robot column's name are stored prefixed.
            column = prefix + column if prefix + column in rows.column_names else column
            values = np.array(rows[column].to_pylist(), dtype=float)
            labels = _cluster_labels(rows, cluster if prefix == "" else _map_only(cluster))
            is_rate = pa.types.is_boolean(rows[column].type)
            out.append(
                Summary(name, (Estimate.of_rate if is_rate else Estimate.of)(values, labels))
            )
    return out


def _map_only(cluster: str) -> str:
    # Episode columns have one value per episode: only a map clustering groups them.
    return "map" if cluster == "map" else "none"


def _cluster_labels(rows: pa.Table, cluster: str) -> np.ndarray | None:
    if cluster == "none":
        return None
    keys = ["method", "seed"]
    # Rows played without a map seed (eval's reset(seed=s)) draw a map per seed: there a map is
    # an episode.
    has_maps = "map_seed" in rows.column_names and rows["map_seed"].null_count < len(rows)
    if cluster == "map" and has_maps:
        keys = ["method", "map_seed"]
    parts = [rows[k].to_pylist() for k in keys if k in rows.column_names]
    return np.array(["/".join(map(str, key)) for key in zip(*parts, strict=True)], dtype=object)


def _episode_view(table: pa.Table) -> pa.Table:
    # One row per (method, seed): the episode columns repeat on every robot row.
    seen: set[tuple[str, int]] = set()
    mask = []
    for key in zip(table["method"].to_pylist(), table["seed"].to_pylist(), strict=True):
        mask.append(key not in seen)
        seen.add(key)
    return table.filter(pa.array(mask))
