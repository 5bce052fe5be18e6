"""Run methods on episodes and collect the metric rows; write them to Parquet.

``run_episode`` plays one seeded episode with a policy and returns typed rows; ``run_episodes``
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
import math
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from gymnasium.spaces import Discrete

import mrpp_bench
from mrpp_bench.baselines.base import Policy
from mrpp_bench.baselines.policies import POLICIES, make_policy
from mrpp_bench.core.config import EnvConfig
from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.metrics import (
    EpisodeMetrics,
    EpisodeTrace,
    RobotMetrics,
    SolverRecord,
    episode_metrics,
    robot_metrics,
)
from mrpp_bench.envs.registration import make
from mrpp_bench.experiments.stats import Estimate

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


class PolicyError(TypeError):
    """A policy object cannot be used: no ``act``, or ``act`` returned no ``{agent: action}``
    or a bad action (wrong type, out of range, a live robot missing, an unknown agent)."""


class PolicyCrash(RuntimeError):
    """A user's policy raised an exception in its own ``reset`` or ``act``.

    Raised ``from`` the policy's exception, so the traceback shows the policy's own frames.
    """


def _is_ours(policy: Any) -> bool:
    # The package's own methods (planners, DQN) raise errors meant for the user as they are
    # (a CheckpointError is a one-line message); everyone else's are bugs to trace.
    module = type(policy).__module__ or ""
    return module == "mrpp_bench" or module.startswith("mrpp_bench.")


def _call_policy(policy: Any, name: str, method: str, *args: Any) -> Any:
    """``policy.<method>(*args)``; a user's policy's exception becomes a ``PolicyCrash``."""
    function = getattr(policy, method)
    if _is_ours(policy):
        return function(*args)
    try:
        return function(*args)
    except Exception as err:
        raise PolicyCrash(
            f"{name}.{method} raised {type(err).__name__}: {err} (in the policy's own code, "
            "not mrpp-bench's; its traceback is above)"
        ) from err


def _action_ranges(env: Any) -> dict[str, tuple[int, int]]:
    """``{agent: (low, high)}``: the integer actions ``low .. high - 1`` of ``Discrete`` spaces."""
    ranges = {}
    for agent in getattr(env, "possible_agents", env.agents):
        space = env.action_space(agent)
        if isinstance(space, Discrete):
            ranges[agent] = (int(space.start), int(space.start + space.n))
    return ranges


def _check_actions(
    env: Any,
    name: str,
    actions: Mapping[str, Any],
    known: frozenset[str],
    ranges: Mapping[str, tuple[int, int]],
) -> None:
    """Raise ``PolicyError`` naming the robot and the action unless ``actions`` are valid.

    Valid: an action for every live robot, only agents of the env (``known``, empty when the
    env does not tell its ``possible_agents``), and for ``Discrete``
    spaces (``ranges``, from ``_action_ranges``) integers (Python or numpy, or a one-element
    integer array) in the space's range.
    """
    if known and not known.issuperset(actions):
        unknown = next(agent for agent in actions if agent not in known)
        possible = env.possible_agents
        raise PolicyError(
            f"{name}.act returned an action for {unknown!r}, which is not an agent of this env "
            f"(its agents are {possible[0]} .. {possible[-1]}): return actions for env.agents "
            "only"
        )
    for agent in env.agents:
        if agent not in actions:
            missing = [a for a in env.agents if a not in actions]
            raise PolicyError(
                f"{name}.act returned no action for live robot(s) {', '.join(missing)}: "
                "return an action for every robot in env.agents"
            )
        action = actions[agent]
        low, high = ranges.get(agent, (None, None))
        if low is None or (type(action) is int and low <= action < high):
            continue  # not a Discrete space (the env checks), or the common case
        if isinstance(action, np.ndarray) and action.size == 1 and action.dtype.kind in "iu":
            value = int(action.reshape(()))
        elif type(action) is int or isinstance(action, np.integer):
            value = int(action)
        else:
            raise PolicyError(
                f"{name}.act returned action {action!r} ({type(action).__name__}) for {agent}: "
                f"an action is an integer in {_action_help(env, low, high)}"
            )
        if not low <= value < high:
            raise PolicyError(
                f"{name}.act returned action {value} for {agent}, outside "
                f"{_action_help(env, low, high)}"
            )


#: What the actions of each action set mean, for messages.
_ACTION_NAMES = {
    "absolute": "0 stay, 1 up, 2 down, 3 left, 4 right",
    "relative": "0 forward, 1 turn left and move, 2 turn right and move, 3 turn back and move, "
    "4 wait",
}


def _action_help(env: Any, low: int, high: int) -> str:
    """``"0..4 (relative: 0 forward, ...)"``: the valid actions, named where the env says."""
    config = getattr(getattr(env, "unwrapped", env), "config", None)
    action_set = getattr(config, "action_set", None)
    names = _ACTION_NAMES.get(action_set) if isinstance(action_set, str) else None
    return f"{low}..{high - 1}" + (f" ({action_set}: {names})" if names else "")


def _policy_name(policy: Any) -> str:
    name = getattr(policy, "name", None)
    # Policy.name is a placeholder: a subclass that keeps it is named by its class.
    if (
        not isinstance(name, str)
        or not name
        or (name == Policy.name and type(policy) is not Policy)
    ):
        return type(policy).__name__
    return name


def check_policy(policy: Any) -> None:
    """Raise ``PolicyError`` unless ``policy`` has a callable ``act``."""
    if not callable(getattr(policy, "act", None)):
        raise PolicyError(
            f"{type(policy).__name__} is not a policy: it has no act(observations, infos) "
            "method; subclass mrpp_bench.baselines.base.Policy and implement act"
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
        try:
            return make_policy(spec, **options)
        except TypeError as err:
            raise ValueError(
                f"method {spec}@{option_text}: {err}; {spec} takes "
                f"{_parameters(POLICIES[spec]) or 'no options'}"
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


@dataclass(frozen=True)
class EpisodeResult:
    """One episode of one method.

    Attributes:
        config_hash: ``EnvConfig.config_hash()`` of the env played (None for other envs).
        map_seed: The ``map_seed`` reset option of the episode (None without one).
    """

    env_id: str
    method: str
    seed: int
    robots: list[RobotMetrics]
    episode: EpisodeMetrics
    trace: EpisodeTrace
    config_hash: str | None = None
    map_seed: int | None = None

    def rows(self) -> list[dict[str, Any]]:
        """Per-robot rows with the episode columns (prefixed ``episode_`` where names clash)."""
        episode = self.episode.as_dict()
        robot_names = set(RobotMetrics.__dataclass_fields__)
        shared = {(f"episode_{k}" if k in robot_names else k): v for k, v in episode.items()}
        base = {
            "env_id": self.env_id,
            "method": self.method,
            "seed": self.seed,
            "map_seed": self.map_seed,
            "config_hash": self.config_hash,
        }
        return [base | robot.as_dict() | shared for robot in self.robots]


def _mapping(policy: Any, name: str) -> Mapping[str, Any]:
    value = getattr(policy, name, None)
    return value if isinstance(value, Mapping) else {}


class EpisodePlay:
    """One episode in progress: the env, its trace, and the checks on each step's actions.

    ``run_episode`` drives one with one policy; the sweep's lockstep runner drives many with
    one batched policy. Both record the same trace, so both give the same rows.

    Args:
        env: The env (already made).
        env_id: The id for the rows.
        seed: The reset seed.
        options: Reset options (``{"map_seed": m}``).
        keep_world: Keep the moving obstacles per step (recordings and figures).
    """

    def __init__(
        self,
        env: Any,
        env_id: str,
        seed: int,
        options: Mapping[str, Any] | None = None,
        keep_world: bool = False,
    ) -> None:
        self.env = env
        self.env_id = env_id
        self.seed = seed
        self.map_seed = None if not options else options.get("map_seed")
        self.keep_world = keep_world
        config = getattr(env.unwrapped, "config", None)
        self.config_hash = config.config_hash() if isinstance(config, EnvConfig) else None
        self.observations, infos = env.reset(seed=seed, options=dict(options) if options else None)
        self.reset_infos = infos
        self.trace = EpisodeTrace(infos)
        if keep_world:
            self.trace.moving.append(np.argwhere(env.state()[1] > 0))
        self.infos = dict(infos)  # every robot's latest info, finished robots' too
        self._known = frozenset(getattr(env, "possible_agents", ()))
        self._ranges = _action_ranges(env)

    @property
    def live(self) -> list[str]:
        """The robots still acting."""
        return list(self.env.agents)

    def step(
        self,
        name: str,
        actions: Any,
        elapsed_s: float,
        searched: Mapping[str, Any] | None = None,
        q_values: Mapping[str, Any] | None = None,
    ) -> None:
        """Check ``actions`` (``PolicyError``), record the decision, and step the env.

        ``elapsed_s`` is the decision's wall time, shared equally among the live robots.
        """
        agents = self.live
        if not isinstance(actions, Mapping):
            raise PolicyError(
                f"{name}.act returned a {type(actions).__name__}; it must return a dict "
                "{agent: action} with an action for every live robot (env.agents)"
            )
        _check_actions(self.env, name, actions, self._known, self._ranges)
        share = elapsed_s / len(agents)
        searched = searched or {}
        self.trace.record_decision(
            {a: searched.get(a, ()) for a in agents}, dict.fromkeys(agents, share)
        )
        if q_values and self.keep_world:
            # Learned policies' action values, for recordings (step = the decision's step).
            self.trace.record_q_values(q_values)
        self.observations, rewards, _, _, infos = self.env.step(dict(actions))
        self.infos.update(infos)
        self.trace.record(infos, rewards)
        if self.keep_world:
            self.trace.moving.append(np.argwhere(self.env.state()[1] > 0))

    def result(self, method: str, policy: Any = None) -> EpisodeResult:
        """The finished episode's rows (planner counters taken from ``policy.stats``)."""
        for agent, stats in _mapping(policy, "stats").items():
            if agent in self.trace.robots:
                self.trace.set_planner_stats(
                    agent,
                    int(getattr(stats, "expansions", 0)),
                    int(getattr(stats, "replans", 0)),
                    int(getattr(stats, "bypasses", 0)),
                )
        record = getattr(policy, "solver_record", None)
        if isinstance(record, SolverRecord):
            self.trace.set_solver_stats(record)
        return EpisodeResult(
            env_id=self.env_id,
            method=method,
            seed=self.seed,
            robots=robot_metrics(self.trace),
            episode=episode_metrics(self.trace),
            trace=self.trace,
            config_hash=self.config_hash,
            map_seed=self.map_seed,
        )


def run_episode(
    env: Any,
    policy: Any,
    seed: int,
    env_id: str | None = None,
    on_step: Callable[[EpisodeTrace], None] | None = None,
    keep_world: bool = False,
    options: Mapping[str, Any] | None = None,
    policy_seed: int | None = None,
) -> EpisodeResult:
    """Play one episode of ``env`` (an env or a registered id) with ``policy`` from ``seed``.

    ``policy`` is best a ``mrpp_bench.baselines.base.Policy``; any object with ``act`` works:
    a missing ``reset`` is skipped, a missing ``searched`` or ``stats`` counts as nothing
    searched and no planner work.

    Decision time is the wall time of ``policy.act``, shared equally among the robots it acted
    for (planners do their work inside ``act``, and the first ``act`` reports the plans made at
    ``reset``, whose time is counted too).

    Args:
        options: Reset options, e.g. ``{"map_seed": m}`` (the map drawn from ``m`` alone).
        policy_seed: The seed handed to ``policy.reset`` (default ``seed``).

    Raises:
        PolicyError: if ``policy`` has no ``act`` or ``act`` returns something other than a
            mapping ``{agent: action}`` with a valid action for every live robot.
        PolicyCrash: if a policy from outside mrpp-bench raises in its ``reset`` or ``act``
            (chained to that exception).
    """
    check_policy(policy)
    if isinstance(env, str):
        env_id, env = env, make(env)
    env_id = env_id or getattr(env.unwrapped, "env_id", None) or type(env).__name__
    name = _policy_name(policy)
    play = EpisodePlay(env, env_id, seed, options, keep_world)
    start = time.perf_counter()
    if callable(getattr(policy, "reset", None)):
        reset_seed = seed if policy_seed is None else policy_seed
        _call_policy(policy, name, "reset", env, play.observations, play.reset_infos, reset_seed)
    pending_s = time.perf_counter() - start  # the reset's planning, counted with the first act
    while env.agents:
        start = time.perf_counter()
        actions = _call_policy(policy, name, "act", play.observations, play.infos)
        elapsed = time.perf_counter() - start + pending_s
        pending_s = 0.0
        play.step(
            name,
            actions,
            elapsed,
            _mapping(policy, "searched"),
            getattr(policy, "q_values", None),
        )
        if on_step is not None:
            on_step(play.trace)
    return play.result(name, policy)


#: Episodes a batched policy plays at once in ``play_lockstep``.
LOCKSTEP_EPISODES = 64


def plays_in_lockstep(policy: Any) -> bool:
    """True for policies that can play many episodes with one call a step (``fork`` and
    ``act_together``, as ``DQNPolicy``: one forward pass for every live robot of them all)."""
    return callable(getattr(policy, "fork", None)) and callable(
        getattr(policy, "act_together", None)
    )


def play_lockstep(
    make_env: Callable[[], Any],
    policy: Any,
    episodes: Iterable[tuple[int, Mapping[str, Any] | None, int]],
    env_id: str,
    finish: Callable[[Any, EpisodeResult], Any] | None = None,
    slots: int = LOCKSTEP_EPISODES,
) -> list[Any]:
    """Play ``episodes`` ``(seed, options, policy_seed)`` ``slots`` at a time with a batched
    policy (``plays_in_lockstep``): each step, one ``act_together`` call for every episode in
    play, each episode its own env and its own ``policy.fork()`` (with its own exploration
    generator, so an episode's actions do not depend on its neighbours). Each episode's rows
    are those ``run_episode`` gives for it, up to the last float bits of batched forward passes
    (which could flip an exact tie between two actions); decision time is the call's wall time
    shared equally among the robots it decided for.

    Args:
        make_env: Makes one env (one per slot).
        policy: The batched policy.
        episodes: What ``run_episode(env, policy, seed, options=..., policy_seed=...)`` takes.
        env_id: The id for the rows.
        finish: ``finish(env, result)`` is stored for an episode instead of its result, called
            as it ends (before its env starts another episode).
        slots: Episodes in play at once.

    Returns:
        One entry per episode, in the order of ``episodes``.
    """
    pending = iter(enumerate(episodes))
    results: dict[int, Any] = {}
    name = _policy_name(policy)
    together = type(policy).act_together

    def begin(slot: _Slot, entry: tuple[int, tuple[int, Mapping[str, Any] | None, int]]) -> None:
        slot.index, (seed, options, reset_seed) = entry
        slot.play = EpisodePlay(slot.env, env_id, seed, options)
        slot.policy.reset(slot.env, slot.play.observations, slot.play.reset_infos, reset_seed)

    in_play: list[_Slot] = []
    for entry in pending:
        slot = _Slot(make_env(), policy.fork())
        begin(slot, entry)
        in_play.append(slot)
        if len(in_play) >= slots:
            break
    while in_play:
        began = time.perf_counter()
        actions = together([s.policy for s in in_play], [s.play.observations for s in in_play])
        elapsed = time.perf_counter() - began
        live = [len(s.play.live) for s in in_play]
        total = sum(live)
        still = []
        for slot, action, n in zip(in_play, actions, live, strict=True):
            slot.play.step(name, action, elapsed * n / total, _mapping(slot.policy, "searched"))
            if slot.env.agents:
                still.append(slot)
                continue
            result = slot.play.result(name, slot.policy)
            results[slot.index] = result if finish is None else finish(slot.env, result)
            entry = next(pending, None)
            if entry is not None:
                begin(slot, entry)
                still.append(slot)
        in_play = still
    return [results[k] for k in range(len(results))]


def play_seeded(
    make_env: Callable[[], Any],
    policy: Any,
    seeds: Iterable[int],
    env_id: str,
    env: Any | None = None,
) -> list[EpisodeResult]:
    """One episode per seed ``s``, reset with ``s`` and the policy seeded ``s``: a batched
    policy (``plays_in_lockstep``: a DQN) plays ``LOCKSTEP_EPISODES`` at once
    (``play_lockstep``), any other one episode at a time on ``env`` (``make_env()`` if None)."""
    if plays_in_lockstep(policy):
        return play_lockstep(make_env, policy, ((s, None, s) for s in seeds), env_id)
    env = env if env is not None else make_env()
    return [run_episode(env, policy, s, env_id=env_id) for s in seeds]


@dataclass
class _Slot:
    """One episode of ``play_lockstep`` in play: its env, its policy twin, its progress."""

    env: Any
    policy: Any
    play: EpisodePlay | None = None
    index: int = -1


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
    progress: Callable[[Iterable[int]], Iterable[int]] | None = None,
    policy: Any | None = None,
    record_first: int = 0,
    on_recorded: Callable[[EpisodeResult, np.ndarray], None] | None = None,
) -> pa.Table:
    """Play ``episodes`` episodes with seeds ``seed .. seed+episodes-1``; per-robot rows.

    ``method`` is a method name or ``package.module:Class`` (``load_method``), unless
    ``policy`` is given. The first ``record_first`` episodes keep their moving obstacles and
    are handed, with the static map, to ``on_recorded`` (which writes recordings). A batched
    policy (``plays_in_lockstep``: a DQN) plays the episodes in lockstep (``play_lockstep``)
    when none is recorded.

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
    if progress is not None:
        seeds = progress(seeds)
    rows: list[dict[str, Any]] = []
    recording = record_first > 0 and on_recorded is not None
    if recording:
        for k, s in enumerate(seeds):
            keep = k < record_first
            result = run_episode(env, policy, s, env_id=env_id, keep_world=keep)
            if keep:
                on_recorded(result, env.state()[0] > 0)
            rows.extend(result.rows())
    else:
        make_env = functools.partial(make, env_id, **(overrides or {}))
        for result in play_seeded(make_env, policy, seeds, env_id, env=env):
            rows.extend(result.rows())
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
    """One column's mean and 95% interval (``mrpp_bench.experiments.stats``): a rate (a
    boolean column) with its Wilson interval, any other column mean ± 1.96 standard errors."""

    name: str
    n: int
    mean: float
    half_width: float
    low: float = math.nan
    high: float = math.nan
    rate: bool = False

    def interval(self, digits: int = 3) -> str:
        """``[low, high]`` for a rate, ``± half`` for a mean (``-`` where undefined)."""
        if self.rate:
            if math.isnan(self.low):
                return "-"
            return f"[{self.low:.{digits}f}, {self.high:.{digits}f}]"
        return "-" if math.isnan(self.half_width) else f"± {self.half_width:.{digits}f}"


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
            estimate = (Estimate.of_rate if is_rate else Estimate.of)(values, labels)
            out.append(
                Summary(
                    name,
                    estimate.n,
                    estimate.mean,
                    estimate.half,
                    estimate.low,
                    estimate.high,
                    is_rate,
                )
            )
    return out


def _map_only(cluster: str) -> str:
    # Episode columns have one value per episode: only a map clustering groups them.
    return "map" if cluster == "map" else "none"


def _cluster_labels(rows: pa.Table, cluster: str) -> np.ndarray | None:
    if cluster == "none":
        return None
    keys = ["method", "seed"]
    if cluster == "map":
        keys = ["method", "map_seed"] if "map_seed" in rows.column_names else keys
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
