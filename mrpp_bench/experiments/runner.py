"""Run methods on episodes and collect the metric rows; write them to Parquet.

``run_episode`` plays one seeded episode with a policy and returns typed rows; ``run_episodes``
plays many (seed, seed+1, ...) and returns a pyarrow table of per-robot rows with the episode
columns alongside; ``write_parquet`` writes it atomically.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mrpp_bench.baselines.policies import Policy, make_policy
from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.metrics import (
    EpisodeMetrics,
    EpisodeTrace,
    RobotMetrics,
    episode_metrics,
    robot_metrics,
)
from mrpp_bench.envs.registration import make


@dataclass(frozen=True)
class EpisodeResult:
    """One episode of one method."""

    env_id: str
    method: str
    seed: int
    robots: list[RobotMetrics]
    episode: EpisodeMetrics
    trace: EpisodeTrace

    def rows(self) -> list[dict[str, Any]]:
        """Per-robot rows with the episode columns (prefixed ``episode_`` where names clash)."""
        episode = self.episode.as_dict()
        robot_names = set(RobotMetrics.__dataclass_fields__)
        shared = {(f"episode_{k}" if k in robot_names else k): v for k, v in episode.items()}
        base = {"env_id": self.env_id, "method": self.method, "seed": self.seed}
        return [base | robot.as_dict() | shared for robot in self.robots]


def run_episode(
    env: Any,
    policy: Policy,
    seed: int,
    env_id: str | None = None,
    on_step: Callable[[EpisodeTrace], None] | None = None,
    keep_world: bool = False,
) -> EpisodeResult:
    """Play one episode of ``env`` (an env or a registered id) with ``policy`` from ``seed``.

    Decision time is the wall time of ``policy.act``, shared equally among the robots it acted
    for (planners do their work inside ``act``, and the first ``act`` reports the plans made at
    ``reset``, whose time is counted too).
    """
    if isinstance(env, str):
        env_id, env = env, make(env)
    env_id = env_id or getattr(env.unwrapped, "env_id", None) or type(env).__name__
    observations, infos = env.reset(seed=seed)
    trace = EpisodeTrace(infos)
    if keep_world:
        trace.moving.append(np.argwhere(env.state()[1] > 0))
    start = time.perf_counter()
    policy.reset(env, observations, infos, seed)
    reset_s = time.perf_counter() - start
    all_infos = dict(infos)
    first = True
    while env.agents:
        agents = list(env.agents)
        start = time.perf_counter()
        actions = policy.act(observations, all_infos)
        elapsed = time.perf_counter() - start + (reset_s if first else 0.0)
        first = False
        share = elapsed / len(agents)
        trace.record_decision(
            {a: policy.searched.get(a, ()) for a in agents}, dict.fromkeys(agents, share)
        )
        observations, rewards, _, _, infos = env.step(actions)
        all_infos.update(infos)
        trace.record(infos, rewards)
        if keep_world:
            trace.moving.append(np.argwhere(env.state()[1] > 0))
        if on_step is not None:
            on_step(trace)
    for agent, stats in policy.stats.items():
        trace.set_planner_stats(agent, stats.expansions, stats.replans, stats.bypasses)
    return EpisodeResult(
        env_id=env_id,
        method=policy.name,
        seed=seed,
        robots=robot_metrics(trace),
        episode=episode_metrics(trace),
        trace=trace,
    )


def run_episodes(
    env_id: str,
    method: str,
    episodes: int,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[Iterable[int]], Iterable[int]] | None = None,
    policy: Policy | None = None,
    record_first: int = 0,
    on_recorded: Callable[[EpisodeResult, np.ndarray], None] | None = None,
) -> pa.Table:
    """Play ``episodes`` episodes with seeds ``seed .. seed+episodes-1``; per-robot rows.

    The first ``record_first`` episodes keep their moving obstacles and are handed, with the
    static map, to ``on_recorded`` (which writes recordings).
    """
    env = make(env_id, **(overrides or {}))
    policy = policy if policy is not None else make_policy(method)
    seeds: Iterable[int] = range(seed, seed + episodes)
    if progress is not None:
        seeds = progress(seeds)
    rows: list[dict[str, Any]] = []
    for k, s in enumerate(seeds):
        keep = k < record_first and on_recorded is not None
        result = run_episode(env, policy, s, env_id=env_id, keep_world=keep)
        if keep:
            on_recorded(result, env.state()[0] > 0)
        rows.extend(result.rows())
    return pa.Table.from_pylist(rows)


def run_methods(
    env_id: str, seed: int, methods: list[str], overrides: dict[str, Any] | None = None
) -> tuple[np.ndarray, dict[str, EpisodeResult]]:
    """The same (env id, seed) episode played by each method, world kept for recordings.

    Returns:
        ``(static obstacles, {method: result})``.
    """
    results = {}
    obstacles = None
    for method in methods:
        env = make(env_id, **(overrides or {}))
        results[method] = run_episode(env, make_policy(method), seed, env_id, keep_world=True)
        obstacles = env.state()[0] > 0
    return obstacles, results


def write_parquet(table: pa.Table, path: str | Path) -> Path:
    """Write ``table`` to ``path`` atomically (a temporary file in the same folder, renamed)."""
    with atomic_output(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


@dataclass(frozen=True)
class Summary:
    """Mean and 95% interval (normal approximation) of one column."""

    name: str
    n: int
    mean: float
    half_width: float


def summarize(
    table: pa.Table, robot_columns: list[str], episode_columns: list[str]
) -> list[Summary]:
    """Means with 95% intervals: robot columns over robots, episode columns over episodes."""
    out = []
    episodes = _episode_view(table)
    for source, columns, prefix in (
        (table, robot_columns, ""),
        (episodes, episode_columns, "episode_"),
    ):
        for name in columns:
            # Episode columns that share a robot column's name are stored prefixed.
            column = prefix + name if prefix + name in source.column_names else name
            values = np.array(source[column].to_pylist(), dtype=float)
            values = values[~np.isnan(values)]
            n = len(values)
            mean = float(values.mean()) if n else math.nan
            half = float(1.96 * values.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
            out.append(Summary(name, n, mean, half))
    return out


def _episode_view(table: pa.Table) -> pa.Table:
    # One row per (method, seed): the episode columns repeat on every robot row.
    seen: set[tuple[str, int]] = set()
    mask = []
    for key in zip(table["method"].to_pylist(), table["seed"].to_pylist(), strict=True):
        mask.append(key not in seen)
        seen.add(key)
    return table.filter(pa.array(mask))
