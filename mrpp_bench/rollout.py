"""Playing episodes: one policy on one env, or many episodes in lockstep with a batched policy.

The one loop every part of the suite plays through (``mrpp-bench eval``, sweeps, training's
evaluations, recordings): ``run_episode`` plays one seeded episode and returns its trace and
metric rows; ``play_lockstep`` and ``play_seeded`` play many with one batched call a step (a
DQN's through one ``StackedWorlds``: one compiled step for all of them).
It sits below ``agents`` and ``experiments`` (both use it) and above ``envs`` and ``core``.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from gymnasium.spaces import Discrete

from mrpp_bench.baselines.base import Policy
from mrpp_bench.core.config import EnvConfig
from mrpp_bench.core.metrics import (
    EpisodeMetrics,
    EpisodeTrace,
    RobotMetrics,
    SolverRecord,
    episode_metrics,
    robot_metrics,
)
from mrpp_bench.core.world import COLLISION_KINDS
from mrpp_bench.envs.registration import make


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


def plays_stacked(policy: Any) -> bool:
    """True for batched policies that also act on stacked arrays (``act_stacked``, as
    ``DQNPolicy``): ``play_lockstep`` then steps its episodes through one ``StackedWorlds``."""
    return plays_in_lockstep(policy) and callable(getattr(policy, "act_stacked", None))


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
    stacked: bool | None = None,
) -> list[Any]:
    """Play ``episodes`` ``(seed, options, policy_seed)`` ``slots`` at a time with a batched
    policy (``plays_in_lockstep``): each step, one call for every episode in play, each episode
    its own env and its own ``policy.fork()`` (with its own exploration generator, so an
    episode's actions do not depend on its neighbours). Each episode's rows are those
    ``run_episode`` gives for it, up to the last float bits of batched forward passes (which
    could flip an exact tie between two actions); decision time is the call's wall time shared
    equally among the robots it decided for.

    With a policy that acts on arrays (``plays_stacked``) and plain envs, the slots' envs are
    the worlds of one ``StackedEnvs``: a step is one ``act_stacked`` call on the stacked
    observations and one compiled step of every world (``StackedEnvs.step``), with the traces
    written from the worlds' arrays; no PettingZoo ``step`` and no per-robot dicts but the
    traces' own. Otherwise each slot's env steps through PettingZoo after one
    ``act_together`` call.

    Args:
        make_env: Makes one env (one per slot).
        policy: The batched policy.
        episodes: What ``run_episode(env, policy, seed, options=..., policy_seed=...)`` takes.
        env_id: The id for the rows.
        finish: ``finish(env, result)`` is stored for an episode instead of its result, called
            as it ends (before its env starts another episode).
        slots: Episodes in play at once.
        stacked: Force the stacked path (True) or the PettingZoo one (False); default: the
            stacked one where it applies.

    Returns:
        One entry per episode, in the order of ``episodes``.
    """
    if stacked is None:
        stacked = plays_stacked(policy)
    if stacked:
        envs, episodes = _stackable_envs(make_env, episodes, slots)
        if envs is not None:
            return _play_stacked(envs, policy, episodes, env_id, finish)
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


def _stackable_envs(
    make_env: Callable[[], Any],
    episodes: Iterable[tuple[int, Mapping[str, Any] | None, int]],
    slots: int,
) -> tuple[list[Any] | None, list[tuple[int, Mapping[str, Any] | None, int]]]:
    """The slots' envs if they can be one ``StackedEnvs``'s worlds (plain
    ``MultiRobotGridEnv`` s with ``float32`` observations), else None; and the episodes."""
    from mrpp_bench.envs.mrpp_env import MultiRobotGridEnv

    episodes = list(episodes)
    envs = [make_env() for _ in range(max(1, min(slots, len(episodes))))]
    plain = all(
        type(env) is MultiRobotGridEnv and env.config.observation_dtype == "float32" for env in envs
    )
    return (envs if plain and episodes else None), episodes


def _play_stacked(
    envs: list[Any],
    policy: Any,
    episodes: list[tuple[int, Mapping[str, Any] | None, int]],
    env_id: str,
    finish: Callable[[Any, EpisodeResult], Any] | None,
) -> list[Any]:
    """Play ``episodes`` in the worlds of one ``StackedEnvs`` made of ``envs`` (one slot
    each, a new episode as one ends). A policy with ``act_stacked`` (``plays_stacked``) decides
    for every world in one call, each world its own ``fork()``; any other policy is copied per
    slot and asked world by world through ``act``, with the observations and infos
    ``run_episode`` would hand it, its actions checked the same way and its decision timed
    the same way. Rows equal ``run_episode``'s, timing aside (tested)."""
    from mrpp_bench.envs.stacked import StackedEnvs

    name = _policy_name(policy)
    together = plays_stacked(policy)
    # A method that reads no observations (the suite's planners) gets none built.
    observe = together or getattr(policy, "reads_observations", True) is not False
    batched = StackedEnvs(envs, observe=observe)
    act_stacked = type(policy).act_stacked if together else None
    twins = [policy.fork() if together else _fresh_copy(policy) for _ in envs]
    plays: list[_StackedPlay | None] = [None] * len(envs)
    index = [-1] * len(envs)
    results: dict[int, Any] = {}
    pending = iter(enumerate(episodes))
    resets = callable(getattr(policy, "reset", None))
    # A batched call's time, shared among the robots acting: per world and robot.
    decided = np.zeros(batched.live.shape) if together else None

    def begin(i: int) -> None:
        entry = next(pending, None)
        if entry is None:
            plays[i] = None
            return
        index[i], (seed, options, reset_seed) = entry
        observations, infos = batched.reset_world(i, seed, dict(options) if options else None)
        if not observe:
            observations = _NO_OBSERVATIONS
        play = plays[i] = _StackedPlay(envs[i], env_id, seed, options, infos, observations)
        if together:
            play.sum_decisions_in(decided[i])
        start = time.perf_counter()
        if resets:
            _call_policy(twins[i], name, "reset", envs[i], observations, infos, reset_seed)
        play.pending_s = time.perf_counter() - start  # counted with the first act

    for i in range(len(envs)):
        begin(i)
    shape = batched.live.shape
    # A batched policy reads no infos: its episodes' traces can be filled from arrays of every
    # world's steps when they end (not lifelong ones, whose traces follow their goals).
    config = envs[0].config
    history = (
        _StepHistory(batched, config.max_steps)
        if together and config.on_goal != "next" and _StepHistory.fits(*shape, config.max_steps)
        else None
    )
    while any(play is not None for play in plays):
        acting = batched.live.copy()
        if together:
            began = time.perf_counter()
            actions = act_stacked(twins, batched.observations, acting)
            share = (time.perf_counter() - began) / max(1, int(acting.sum()))
            decided += np.where(acting, share, 0.0)  # every world's row at once
        else:
            actions = np.zeros(shape, dtype=np.int64)
            for i, play in enumerate(plays):
                if play is not None:
                    actions[i] = play.ask(twins[i], name)
        rewards = batched.step(actions)
        collisions = batched.stack.collision
        observations = None if together else batched.observations if observe else _NO_OBSERVATIONS
        if history is not None:
            history.record([i for i, play in enumerate(plays) if play is not None], acting, rewards)
        for i, play in enumerate(plays):
            if play is None:
                continue
            if history is None:
                play.record(i, acting[i], collisions[i], rewards[i], observations)
            if envs[i].agents:
                continue
            if history is not None:
                history.fill(i, play.trace)
            result = play.result(name, twins[i])
            results[index[i]] = result if finish is None else finish(envs[i], result)
            begin(i)
    return [results[k] for k in range(len(results))]


class _StepHistory:
    """The steps of every world of a ``StackedEnvs`` at once, each episode's trace filled from
    them when it ends (``fill``): what ``_StackedPlay.record`` writes step by step (cells,
    steps, reached, collisions, rewards of the robots that acted), with one array write a step
    for all worlds instead of Python per world and robot. Not for lifelong episodes."""

    #: The most memory the arrays may take; beyond it the play records step by step.
    MAX_BYTES = 256 * 2**20
    _BYTES_PER_ENTRY = 1 + 16 + 8 + 1 + 8 + 8  # acted, cell, steps, reached, collided, reward

    def __init__(self, batched: Any, max_steps: int) -> None:
        worlds, robots = batched.live.shape
        self._batched = batched
        self._names = list(batched.envs[0].possible_agents)
        self.t = np.zeros(worlds, dtype=np.int64)
        self.acted = np.zeros((worlds, max_steps, robots), dtype=bool)
        self.cells = np.zeros((worlds, max_steps, robots, 2), dtype=np.int64)
        self.steps = np.zeros((worlds, max_steps, robots), dtype=np.int64)
        self.reached = np.zeros((worlds, max_steps, robots), dtype=bool)
        self.collided = np.zeros((worlds, max_steps, robots), dtype=np.int64)
        self.rewards = np.zeros((worlds, max_steps, robots), dtype=np.float64)

    @classmethod
    def fits(cls, worlds: int, robots: int, max_steps: int) -> bool:
        return worlds * robots * max_steps * cls._BYTES_PER_ENTRY <= cls.MAX_BYTES

    def record(self, worlds: list[int], acting: np.ndarray, rewards: np.ndarray) -> None:
        """The step just taken by ``worlds`` (those in play): ``acting`` the robots live at its
        start and ``rewards`` its rewards (``[W, n]`` both), the rest read from the stack."""
        if not worlds:
            return
        w = np.asarray(worlds, dtype=np.int64)
        t = self.t[w]
        stack = self._batched.stack
        self.acted[w, t] = acting[w]
        self.cells[w, t] = stack.positions[w]
        self.steps[w, t] = stack.steps[w]
        self.reached[w, t] = stack.reached[w]
        self.collided[w, t] = stack.collision[w]
        self.rewards[w, t] = rewards[w]
        self.t[w] = t + 1

    def fill(self, i: int, trace: EpisodeTrace) -> None:
        """Write world ``i``'s episode into ``trace`` (as ``record_robots`` would have, step by
        step) and start the world's next episode from step 0."""
        length = int(self.t[i])
        acted = self.acted[i, :length]
        for k, agent in enumerate(self._names):
            mask = acted[:, k]
            moved = np.flatnonzero(mask)
            if not len(moved):
                continue
            robot = trace.robots[agent]
            robot.cells.extend(map(tuple, self.cells[i, moved, k].tolist()))
            robot.rewards.extend(self.rewards[i, moved, k].tolist())
            last = int(moved[-1])
            robot.steps = int(self.steps[i, last, k])
            robot.reached = bool(self.reached[i, last, k])
            codes = self.collided[i, moved, k]
            for code in codes[codes > 0].tolist():
                robot.collisions[COLLISION_KINDS[code]] += 1
        trace.length += length
        self.t[i] = 0


class _StackedPlay(EpisodePlay):
    """An ``EpisodePlay`` whose env steps inside a ``StackedEnvs`` (``_play_stacked``): the
    reset is done, and each step is recorded from the world's arrays (the infos the env's own
    ``step`` would return, built by its ``_infos``)."""

    def __init__(
        self,
        env: Any,
        env_id: str,
        seed: int,
        options: Mapping[str, Any] | None,
        infos: dict[str, dict],
        observations: dict[str, Any],
    ) -> None:
        self.env, self.env_id, self.seed = env, env_id, seed
        self.map_seed = None if not options else options.get("map_seed")
        self.keep_world = False
        self.config_hash = env.config.config_hash()
        self.observations = observations
        self.reset_infos = infos
        self.trace = EpisodeTrace(infos)
        self.infos = dict(infos)
        self.pending_s = 0.0
        self._names = list(env.possible_agents)
        self._index = {agent: k for k, agent in enumerate(self._names)}
        self._known = frozenset(self._names)
        self._ranges = _action_ranges(env)
        self._decision_s = np.zeros(len(self._names))

    def sum_decisions_in(self, row: np.ndarray) -> None:
        """Take the decision seconds of this world's robots from ``row`` (a view of the
        stacked play's array, zero: ``result`` leaves it so), to which a batched call's share
        is added for each robot acting, in step order as the trace would sum them; handed to
        the trace by ``result``."""
        self._decision_s = row

    def result(self, method: str, policy: Any = None) -> EpisodeResult:
        decided = self._decision_s.tolist()
        self.trace.record_decision(None, dict(zip(self._names, decided, strict=True)))
        self._decision_s[:] = 0.0
        return super().result(method, policy)

    def ask(self, policy: Any, name: str) -> np.ndarray:
        """``policy.act`` on this world, checked and recorded as ``run_episode`` does: the
        world's row of actions (0 for robots not live)."""
        agents = list(self.env.agents)
        start = time.perf_counter()
        actions = _call_policy(policy, name, "act", self.observations, self.infos)
        elapsed = time.perf_counter() - start + self.pending_s
        self.pending_s = 0.0
        if not isinstance(actions, Mapping):
            raise PolicyError(
                f"{name}.act returned a {type(actions).__name__}; it must return a dict "
                "{agent: action} with an action for every live robot (env.agents)"
            )
        _check_actions(self.env, name, actions, self._known, self._ranges)
        searched = _mapping(policy, "searched")
        share = elapsed / len(agents)
        self.trace.record_decision(
            {a: searched.get(a, ()) for a in agents}, dict.fromkeys(agents, share)
        )
        row = np.zeros(len(self._names), dtype=np.int64)
        index = self._index
        for agent in agents:
            row[index[agent]] = int(np.asarray(actions[agent]).reshape(()))
        return row

    def record(
        self,
        world: int,
        acting: np.ndarray,
        collision: np.ndarray,
        rewards: np.ndarray,
        observations: np.ndarray | None,
    ) -> None:
        """Record the step of world ``world`` for its robots ``acting`` (a mask); with
        ``observations`` (the stack's), keep theirs as the env's ``step`` returns them."""
        names = self._names
        acted = np.flatnonzero(acting)
        agents = [names[k] for k in acted.tolist()]
        if observations is None:
            # A batched policy reads no infos: the trace straight from the world's arrays
            # (what ``_infos`` would put in them); ``self.infos`` stays the reset's.
            world = self.env.world
            lifelong = self.trace.lifelong
            self.trace.record_robots(
                agents,
                world.positions[acted].tolist(),
                world.steps[acted].tolist(),
                world.reached[acted].tolist(),
                collision[acted].tolist(),
                rewards[acted].tolist(),
                world.goals[acted].tolist() if lifelong else None,
                world.goals_reached[acted].tolist() if lifelong else None,
                world.goal_issued[acted].tolist() if lifelong else None,
                world.goal_lb[acted].tolist() if lifelong else None,
            )
            return
        infos = self.env._infos(acted, collision)
        self.infos.update(infos)
        self.trace.record(infos, dict(zip(agents, rewards[acted].tolist(), strict=True)))
        if observations is _NO_OBSERVATIONS:
            return  # the method reads none (``Policy.reads_observations``)
        mine = observations[world]
        self.observations = {
            agent: mine[k].astype(np.float32)
            for agent, k in zip(agents, acted.tolist(), strict=True)
        }


#: What ``act`` gets for observations in stacked play when its method reads none.
_NO_OBSERVATIONS: Mapping[str, Any] = MappingProxyType({})

#: Episodes a planner plays at once in ``play_episodes`` (one copy of the policy each).
STACKED_PLANNER_EPISODES = 16


def _fresh_copy(policy: Any) -> Any:
    """A copy of ``policy`` to reset on another episode: its envs are shared, not copied
    (``reset`` replaces them), everything else is its own."""
    memo = {id(v): v for v in vars(policy).values() if hasattr(v, "possible_agents")}
    return copy.deepcopy(policy, memo)


def play_episodes(
    make_env: Callable[[], Any],
    policy: Any,
    episodes: Iterable[tuple[int, Mapping[str, Any] | None, int]],
    env_id: str,
    finish: Callable[[Any, EpisodeResult], Any] | None = None,
    env: Any | None = None,
    stacked: bool = True,
) -> list[Any]:
    """Play ``episodes`` ``(seed, options, policy_seed)`` the fastest way that gives
    ``run_episode``'s rows: a batched policy in lockstep (``play_lockstep``); one of the suite's
    own methods (``mrpp_bench.baselines``) ``STACKED_PLANNER_EPISODES`` at a time in the worlds
    of one ``StackedEnvs`` (a copy of the policy each, asked world by world: no PettingZoo
    ``step``); anyone else's one episode at a time through ``run_episode`` on ``env``
    (``make_env()`` if None). ``finish`` as in ``play_lockstep``; ``stacked=False`` plays
    through PettingZoo only (lockstep for a batched policy, else one at a time), to compare."""
    episodes = list(episodes)
    if plays_in_lockstep(policy):
        return play_lockstep(make_env, policy, episodes, env_id, finish, stacked=stacked)
    if stacked and _is_ours(policy):
        envs, episodes = _stackable_envs(make_env, episodes, STACKED_PLANNER_EPISODES)
        if envs is not None:
            return _play_stacked(envs, policy, episodes, env_id, finish)
    env = env if env is not None else make_env()
    results = []
    for seed, options, reset_seed in episodes:
        result = run_episode(env, policy, seed, env_id, options=options, policy_seed=reset_seed)
        results.append(result if finish is None else finish(env, result))
    return results


def play_seeded(
    make_env: Callable[[], Any],
    policy: Any,
    seeds: Iterable[int],
    env_id: str,
    env: Any | None = None,
    finish: Callable[[Any, EpisodeResult], Any] | None = None,
) -> list[Any]:
    """One episode per seed ``s``, reset with ``s`` and the policy seeded ``s``
    (``play_episodes``: a DQN in lockstep, the suite's planners in stacked worlds, other
    policies one episode at a time on ``env``, ``make_env()`` if None; ``finish`` as there)."""
    episodes = ((s, None, s) for s in seeds)
    return play_episodes(make_env, policy, episodes, env_id, finish=finish, env=env)


@dataclass
class _Slot:
    """One episode of ``play_lockstep`` in play: its env, its policy twin, its progress."""

    env: Any
    policy: Any
    play: EpisodePlay | None = None
    index: int = -1
