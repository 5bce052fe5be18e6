"""Sweeps: an experiment file's envs x methods x maps x runs, in chunks, locally or on Ray.

The product is split into chunks (one env, one method, a block of maps with all their runs).
Each chunk is played by a worker (a local process pool, or Ray tasks on a cluster or a local
Ray runtime), returned to the driver as an Arrow table and written as one Parquet file, to a
temporary name then renamed; after each file the manifest (``manifest.json``: every file's
SHA-256, the package version, git commit, the resolved experiment and env configs) is
rewritten the same way. ``--resume`` plays only the chunks without a file. Every method of a
sweep plays the same (map seed, run) episodes: run ``r`` of map ``m`` is
``env.reset(seed=r, options={"map_seed": base_seed + m})``.

Rows are keyed by ``env_id``, ``config_hash``, ``method`` (the file's label), ``map_seed``,
``run`` and ``agent`` (the robot). Learned policies that can (``fork`` and ``act_together``,
as ``DQNPolicy``) play many episodes of a chunk in lockstep: one forward pass for every live
robot of ``LOCKSTEP_EPISODES`` episodes.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

import mrpp_bench
from mrpp_bench.baselines.policies import POLICIES
from mrpp_bench.core.config import ConfigError
from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.libc import c_library
from mrpp_bench.envs.registration import PRESETS, check_env_id, make
from mrpp_bench.experiments.runner import git_commit, git_dirty, load_method
from mrpp_bench.experiments.spec import Experiment, ExperimentError, _line_of
from mrpp_bench.rollout import (
    LOCKSTEP_EPISODES,
    EpisodeResult,
    play_episodes,
    play_lockstep,
    plays_in_lockstep,
)

MANIFEST = "manifest.json"
CHUNK_DIR = "chunks"
BACKENDS = ("local", "ray")
#: Columns that hold wall times: equal rows from two sweeps differ only here.
TIMING_COLUMNS = ("decision_ms", "episode_decision_ms", "solver_ms")


@dataclass(frozen=True)
class Chunk:
    """One unit of work: ``method`` on env ``env_index``, maps ``map_start .. map_stop - 1``
    (map seeds ``base_seed + m``), runs ``0 .. runs - 1`` on each."""

    env_index: int
    env_id: str
    overrides: tuple[tuple[str, Any], ...]
    method: str
    spec: str
    base_seed: int
    map_start: int
    map_stop: int
    runs: int

    @property
    def key(self) -> str:
        slug = self.env_id.replace("/", "_")
        return (
            f"e{self.env_index:02d}-{slug}-{self.method}-m{self.map_start:06d}-{self.map_stop:06d}"
        )

    @property
    def episodes(self) -> int:
        return (self.map_stop - self.map_start) * self.runs

    def episode_keys(self) -> Iterator[tuple[int, int]]:
        """``(map_seed, run)`` of each episode, map by map."""
        for m in range(self.map_start, self.map_stop):
            for run in range(self.runs):
                yield self.base_seed + m, run


def policy_seed(map_seed: int, run: int) -> int:
    """The seed a policy's ``reset`` gets for run ``run`` of map ``map_seed`` (its own
    exploration, e.g. ``dqn:...@eps=0.05``): different on every (map, run)."""
    return int(np.random.SeedSequence([map_seed, run]).generate_state(1)[0])


def env_methods(experiment: Experiment, k: int) -> list[tuple[str, str, str | None]]:
    """``(label, spec, reason)`` for each method the file runs on env ``k``: ``reason`` says why
    the method cannot play it (``Policy.applies_to``, e.g. a one-shot solver on a map with
    moving obstacles) and is None for the methods that play it."""
    entry = experiment.envs[k]
    wanted = set(entry.methods) if entry.methods is not None else None
    try:
        config = PRESETS[entry.id].build(**entry.override_dict) if entry.id in PRESETS else None
    except (ConfigError, ValueError, TypeError):
        config = None  # check_experiment names the bad override, with its line
    out = []
    for label, spec in experiment.methods:
        if wanted is not None and label not in wanted:
            continue
        method = None if ":" in spec else POLICIES.get(spec.partition("@")[0])
        check = getattr(method, "applies_to", None)
        out.append((label, spec, check(config) if check and config is not None else None))
    return out


def plan_chunks(experiment: Experiment, size: str) -> list[Chunk]:
    """The chunks of ``experiment`` at ``size``: env by env, block of maps by block of maps,
    every method of a block together (so a sweep stopped part-way holds paired episodes).

    An env runs the methods its ``methods`` list names (all by default), less those that
    cannot play it (``env_methods``; the manifest lists them with the reason)."""
    chosen = experiment.size(size)
    maps_per_chunk = max(1, experiment.chunk_episodes // chosen.runs)
    chunks = []
    for k, env in enumerate(experiment.envs):
        playing = [(label, spec) for label, spec, why in env_methods(experiment, k) if not why]
        for start in range(0, chosen.maps, maps_per_chunk):
            for label, spec in playing:
                chunks.append(
                    Chunk(
                        env_index=k,
                        env_id=env.id,
                        overrides=env.overrides,
                        method=label,
                        spec=_absolute_spec(spec, experiment),
                        base_seed=experiment.base_seed,
                        map_start=start,
                        map_stop=min(start + maps_per_chunk, chosen.maps),
                        runs=chosen.runs,
                    )
                )
    return chunks


def _absolute_spec(spec: str, experiment: Experiment) -> str:
    # Checkpoint paths are read relative to the working folder; workers (Ray's too) may run
    # elsewhere, so hand them absolute paths.
    if spec.startswith("dqn:"):
        path, sep, option = spec.removeprefix("dqn:").partition("@")
        return f"dqn:{Path(path).resolve()}{sep}{option}"
    return spec


def _file_error(experiment: Experiment, where: str, section: str | None, key: str, k: int, err):
    text = Path(experiment.path).read_text(encoding="utf-8") if experiment.path else ""
    line = _line_of(text, section, key, k) if text else None
    at = experiment.path + (f", line {line}" if line else "")
    return ExperimentError(f"{at}: {where}: {err}")


def check_experiment(experiment: Experiment) -> dict[str, Any]:
    """Make every env and load every method once, before any work starts.

    Returns:
        ``{"envs": [{id, overrides, config, config_hash}], "methods": {label: info}}`` for the
        manifest (a checkpoint's SHA-256 is part of its method's info).

    Raises:
        ExperimentError: naming the field and line of an env or method that does not work
            (unknown id, bad override, fixed map, missing checkpoint, checkpoint of another
            env, ...).
    """
    envs_info = []
    envs = []
    for k, entry in enumerate(experiment.envs):
        try:
            check_env_id(entry.id)
        except (ValueError, KeyError) as err:
            raise _file_error(experiment, f"envs[{k}].id", "envs", "id", k, err) from err
        try:
            env = make(entry.id, **entry.override_dict)
        except (ConfigError, ValueError, TypeError, KeyError) as err:
            raise _file_error(
                experiment, f"envs[{k}].overrides", "envs", "overrides", k, err
            ) from err
        if getattr(env.unwrapped, "_fixed_map", None) is not None:
            raise _file_error(
                experiment,
                f"envs[{k}].id",
                "envs",
                "id",
                k,
                f"{entry.id} plays a fixed map; sweeps draw maps from map seeds, so use a "
                "generated-map env (PaperStatic, Random-*, Moving-*, ...)",
            )
        config = env.unwrapped.config
        envs.append(env)
        envs_info.append(
            {
                "id": entry.id,
                "overrides": entry.override_dict,
                "config": json.loads(config.to_json()),
                "config_hash": config.config_hash(),
            }
        )
    hashes = [info["config_hash"] for info in envs_info]
    for k, config_hash in enumerate(hashes):
        if config_hash in hashes[:k]:
            first = hashes.index(config_hash)
            raise _file_error(
                experiment,
                f"envs[{k}]",
                "envs",
                "id",
                k,
                f"resolves to the same config as envs[{first}] (config hash {config_hash}): "
                "their rows could not be told apart; drop one",
            )
    methods_info = {}
    for label, spec in experiment.methods:
        absolute = _absolute_spec(spec, experiment)
        try:
            policy = load_method(absolute)
        except (ValueError, TypeError, ImportError, OSError) as err:
            raise _file_error(experiment, f"methods.{label}", "methods", label, 0, err) from err
        signature = getattr(policy, "signature", None)
        info: dict[str, Any] = {"spec": spec}
        if signature is not None:
            for env, entry in zip(envs, experiment.envs, strict=True):
                if entry.methods is not None and label not in entry.methods:
                    continue
                shared = bool(getattr(policy, "any_robot_count", False))
                try:
                    signature.check_matches(type(signature).of(env), spec, any_robot_count=shared)
                except ValueError as err:
                    from mrpp_bench.agents.checkpoint import observation_overrides

                    seeing = observation_overrides(
                        signature, dict(getattr(policy, "env_overrides", {})), env, shared
                    )
                    message = f"{err} ({entry.id})"
                    if seeing:  # the checkpoint fits these episodes once it sees its options
                        table = ", ".join(f"{k} = {json.dumps(v)}" for k, v in seeing.items())
                        message += (
                            f"; in this file, give {entry.id}'s entry overrides = {{ {table} }} "
                            "(observation options: the same episodes)"
                        )
                    raise _file_error(
                        experiment, f"methods.{label}", "methods", label, 0, message
                    ) from err
            info["checkpoint_sha256"] = _sha256(Path(str(policy.source)))
        methods_info[label] = info
    skipped = [
        {"env": entry.id, "method": label, "reason": why}
        for k, entry in enumerate(experiment.envs)
        for label, _, why in env_methods(experiment, k)
        if why
    ]
    return {"envs": envs_info, "methods": methods_info, "skipped": skipped}


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# -- workers ------------------------------------------------------------------------------------

_CACHE: dict[Any, Any] = {}


def _cached(key: Any, build: Callable[[], Any]) -> Any:
    # A worker plays many chunks: load each checkpoint and make each env once.
    if key not in _CACHE:
        _CACHE[key] = build()
    return _CACHE[key]


def _limit_threads() -> None:
    # One worker per core: torch's own thread pool would oversubscribe them.
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _static_cells(env: Any) -> int:
    return int(np.count_nonzero(env.unwrapped.state()[0]))


def _rows(chunk: Chunk, result: EpisodeResult, map_seed: int, run: int, static_cells: int):
    extra = {"run": run, "map_static_cells": static_cells}
    return [row | extra | {"method": chunk.method} for row in result.rows()]


#: Schema metadata key of a played chunk's wall time (seconds), read into the manifest.
WALL_KEY = b"mrpp_bench.wall_s"


def run_chunk(chunk: Chunk) -> pa.Table:
    """Play every episode of ``chunk``; its rows, map by map, run by run, robot by robot (the
    wall time it took in the schema metadata, ``WALL_KEY``)."""
    begin = time.perf_counter()
    table = _play_chunk(chunk)
    return table.replace_schema_metadata({WALL_KEY: str(time.perf_counter() - begin).encode()})


def _play_chunk(chunk: Chunk) -> pa.Table:
    policy = _cached(("method", chunk.spec), lambda: load_method(chunk.spec))
    _limit_threads()
    rows: list[dict[str, Any]] = []
    if plays_in_lockstep(policy):
        for result, map_seed, run, cells in _lockstep(chunk, policy):
            rows.extend(_rows(chunk, result, map_seed, run, cells))
    else:
        # The suite's planners in stacked worlds, users' policies one episode at a time.
        env = _cached(
            ("env", chunk.env_id, chunk.overrides),
            lambda: make(chunk.env_id, **dict(chunk.overrides)),
        )
        keys = list(chunk.episode_keys())
        played = play_episodes(
            lambda: make(chunk.env_id, **dict(chunk.overrides)),
            policy,
            ((run, {"map_seed": m}, policy_seed(m, run)) for m, run in keys),
            chunk.env_id,
            finish=lambda env, result: (result, _static_cells(env)),
            env=env,
        )
        for (map_seed, run), (result, cells) in zip(keys, played, strict=True):
            rows.extend(_rows(chunk, result, map_seed, run, cells))
    return pa.Table.from_pylist(rows)


def _lockstep(chunk: Chunk, policy: Any) -> list[tuple[EpisodeResult, int, int, int]]:
    """The chunk's episodes played ``LOCKSTEP_EPISODES`` at a time with one batched policy."""
    keys = list(chunk.episode_keys())
    played = play_lockstep(
        lambda: make(chunk.env_id, **dict(chunk.overrides)),
        policy,
        ((run, {"map_seed": m}, policy_seed(m, run)) for m, run in keys),
        chunk.env_id,
        finish=lambda env, result: (result, _static_cells(env)),
        slots=LOCKSTEP_EPISODES,
    )
    return [(result, m, run, cells) for (m, run), (result, cells) in zip(keys, played, strict=True)]


def _init_worker(driver_pid: int) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    # Ctrl-C in a terminal reaches the whole process group: the driver alone handles it (it
    # stops the workers), so no worker prints a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        # Die with the driver (killed, even by SIGKILL) instead of playing on orphaned.
        libc = c_library()
        if libc is not None:
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != driver_pid:
        os._exit(1)  # the driver died before the line above took effect


# -- driver -------------------------------------------------------------------------------------


@dataclass
class SweepOutcome:
    """What a sweep did: where, how many chunks were played now and before, the wall time."""

    out: Path
    chunks_total: int
    chunks_run: int
    chunks_reused: int
    episodes: int
    wall_s: float
    recordings: list[Path] = field(default_factory=list)


def chunk_path(out: Path, chunk: Chunk) -> Path:
    return out / CHUNK_DIR / f"{chunk.key}.parquet"


def _write_json(path: Path, data: dict[str, Any]) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=repr) + "\n")


def read_manifest(out: str | Path) -> dict[str, Any]:
    """The manifest of a results folder.

    Raises:
        FileNotFoundError: if ``out`` holds no sweep (no ``manifest.json``).
    """
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(
            f"{out} holds no sweep results (no {MANIFEST}); run `mrpp-bench sweep FILE --out {out}`"
        )
    return json.loads(path.read_text(encoding="utf-8"))


def _start_manifest(
    out: Path, experiment: Experiment, size: str, checked: dict[str, Any], chunks: list[Chunk]
) -> dict[str, Any]:
    return {
        "experiment": experiment.as_dict(),
        "experiment_file": experiment.path,
        "fingerprint": experiment.fingerprint(),
        "size": size,
        "maps": experiment.size(size).maps,
        "runs": experiment.size(size).runs,
        "envs": checked["envs"],
        "methods": checked["methods"],
        "skipped": checked.get("skipped", []),
        "version": mrpp_bench.__version__,
        "git_commit": git_commit(),
        "git_dirty": git_dirty(),
        "chunks_total": len(chunks),
        "episodes_total": sum(c.episodes for c in chunks),
        "chunks": {},
    }


def _check_resumable(
    out: Path,
    manifest: dict[str, Any],
    experiment: Experiment,
    size: str,
    checked: dict[str, Any],
) -> None:
    if manifest.get("fingerprint") != experiment.fingerprint():
        old = manifest.get("experiment", {})
        new = json.loads(json.dumps(experiment.as_dict(), default=repr))  # as the manifest has it
        changed = sorted(
            k for k in new if k not in ("sizes", "description") and old.get(k) != new[k]
        )
        raise ExperimentError(
            f"{out} holds a sweep of another experiment (fields that differ: "
            f"{', '.join(changed) or 'the settings'}); resume with the file it was made "
            "with, or pick another --out"
        )
    if manifest.get("size") != size:
        raise ExperimentError(
            f"{out} holds the {manifest.get('size')!r} size of this experiment; resume with "
            f"--size {manifest.get('size')}, or pick another --out for {size!r}"
        )
    chosen = experiment.size(size)
    if (manifest.get("maps"), manifest.get("runs")) != (chosen.maps, chosen.runs):
        raise ExperimentError(
            f"{out} holds {manifest.get('maps')} maps x {manifest.get('runs')} runs, but "
            f"[sizes.{size}] now says maps = {chosen.maps}, runs = {chosen.runs}; a changed "
            "size is a new sweep: pick another --out (or restore the size to finish this one)"
        )
    old_envs = [(e["id"], e["config_hash"]) for e in manifest.get("envs", [])]
    new_envs = [(e["id"], e["config_hash"]) for e in checked["envs"]]
    if old_envs != new_envs:
        raise ExperimentError(
            f"{out} was played with other env configs ({old_envs}); this package resolves "
            f"them to {new_envs}. Rows of both would mix: pick another --out"
        )
    for label, info in checked["methods"].items():
        before = manifest.get("methods", {}).get(label, {}).get("checkpoint_sha256")
        if before != info.get("checkpoint_sha256"):
            raise ExperimentError(
                f"{out} was played with another checkpoint for method {label!r} (its SHA-256 "
                "changed since): pick another --out, or restore that checkpoint to finish"
            )


def _verified_done(out: Path, chunks: list[Chunk], manifest: dict[str, Any]) -> set[str]:
    """Chunks whose file is whole: listed with a matching hash, or present but unlisted (the
    run stopped between the rename and the manifest) and readable. Others are played again."""
    done = set()
    listed = manifest["chunks"]
    for chunk in chunks:
        path = chunk_path(out, chunk)
        if not path.is_file():
            listed.pop(chunk.key, None)
            continue
        digest = _sha256(path)
        entry = listed.get(chunk.key)
        if entry is not None and entry["sha256"] != digest:
            path.unlink()  # changed since it was written: play it again
            listed.pop(chunk.key)
            continue
        if entry is None:
            try:
                rows = pq.read_metadata(path).num_rows
            except (OSError, pa.ArrowInvalid):
                path.unlink()
                continue
            listed[chunk.key] = {
                "file": f"{CHUNK_DIR}/{path.name}",
                "sha256": digest,
                "rows": rows,
                "episodes": chunk.episodes,
            }
        done.add(chunk.key)
    for stale in (out / CHUNK_DIR).glob(".*.tmp"):
        stale.unlink()  # a write cut short: never read
    return done


def sweep(
    experiment: Experiment,
    size: str = "quick",
    out: str | Path | None = None,
    backend: str = "local",
    workers: int | None = None,
    resume: bool = False,
    progress: bool = True,
    ray_address: str | None = None,
    record: bool = True,
) -> SweepOutcome:
    """Run (or finish) a sweep; see the module docstring.

    Args:
        experiment: A checked experiment (``load_experiment``).
        size: ``quick``, ``paper`` or ``full`` (as the file defines them).
        out: The results folder (default: the file's ``output_dir``).
        backend: ``local`` (a process pool; no server) or ``ray``.
        workers: Processes (local) or CPUs of a local Ray runtime; default all cores. With
            ``local`` and 1 worker the chunks run in this process.
        resume: Finish the sweep in ``out``, playing only the chunks without a file.
        progress: Show a progress bar (episodes, rate, ETA).
        ray_address: An existing Ray cluster (``ray.init(address=...)``); None starts a local
            runtime (or joins ``RAY_ADDRESS`` when set).
        record: Write Rerun recordings of the file's ``record_episodes`` (needs the record
            extra; skipped quietly without it only when ``record_episodes`` is 0).

    Raises:
        ExperimentError: for a bad experiment, size, or results folder (one of another sweep,
            or one already holding this sweep without ``resume``).
        ValueError: for an unknown backend or ``workers < 1``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out = Path(out if out is not None else experiment.output_dir)
    chunks = plan_chunks(experiment, size)
    manifest_path = out / MANIFEST
    for stale in out.glob(f".{MANIFEST}.*.tmp"):
        stale.unlink()  # a manifest write cut short: the last whole one (if any) stands
    if manifest_path.is_file():
        if not resume:
            raise ExperimentError(
                f"{out} already holds sweep results; add --resume to finish that sweep, or "
                "pick another --out"
            )
        manifest = read_manifest(out)
        checked = check_experiment(experiment)
        _check_resumable(out, manifest, experiment, size, checked)
    elif out.exists() and any(out.iterdir()):
        raise ExperimentError(f"{out} is not empty and holds no sweep; pick another --out")
    else:
        manifest = None
        checked = check_experiment(experiment)
    if manifest is None:
        manifest = _start_manifest(out, experiment, size, checked, chunks)
        _write_json(manifest_path, manifest)
    done = _verified_done(out, chunks, manifest)
    _write_json(manifest_path, manifest)
    todo = [c for c in chunks if c.key not in done]

    began = time.perf_counter()
    bar = _progress(chunks, todo, progress)

    def finished(chunk: Chunk, table: pa.Table) -> None:
        # The chunk's file and its manifest entry are written as one step: an interrupt that
        # arrives meanwhile waits until both are on disk.
        with _signals_held():
            _record(chunk, table)
        bar.update(chunk.episodes)

    def _record(chunk: Chunk, table: pa.Table) -> None:
        path = chunk_path(out, chunk)
        played = (table.schema.metadata or {}).get(WALL_KEY)
        table = table.replace_schema_metadata({b"mrpp_bench.chunk": json.dumps(chunk.key).encode()})
        with atomic_output(path) as tmp:
            pq.write_table(table, tmp)
        manifest["chunks"][chunk.key] = {
            "file": f"{CHUNK_DIR}/{path.name}",
            "sha256": _sha256(path),
            "rows": table.num_rows,
            "episodes": chunk.episodes,
        }
        if played is not None:  # the worker's wall time for the chunk (for planning sweeps)
            manifest["chunks"][chunk.key]["wall_s"] = round(float(played), 2)
        _write_json(manifest_path, manifest)

    try:
        if backend == "ray":
            _run_ray(todo, workers, ray_address, finished)
        elif workers == 1 or len(todo) <= 1:
            for chunk in todo:
                finished(chunk, run_chunk(chunk))
        else:
            _run_pool(todo, workers, finished)
    finally:
        bar.close()
    recordings = []
    if record and experiment.record_episodes:
        recordings = write_recordings(experiment, size, out)
    return SweepOutcome(
        out=out,
        chunks_total=len(chunks),
        chunks_run=len(todo),
        chunks_reused=len(chunks) - len(todo),
        episodes=sum(c.episodes for c in chunks),
        wall_s=time.perf_counter() - began,
        recordings=recordings,
    )


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for the block: one that arrives meanwhile is handled as it
    would have been (the handler in place before, or the default action) when the block ends.
    In the main thread only (elsewhere Python cannot handle signals; the block runs as is)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {
        signum: signal.signal(signum, lambda signum, frame: received.append(signum))
        for signum in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if received:
            signum = received[0]
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


class _LogLines:
    """Progress as a line a minute, where no terminal shows a bar (nohup, a cluster job)."""

    def __init__(self, total: int, done: int, every_s: float = 60.0) -> None:
        self.total, self.done, self.every_s = total, done, every_s
        self.start_done, self.began = done, time.perf_counter()
        self.last = self.began

    def update(self, episodes: int) -> None:
        self.done += episodes
        now = time.perf_counter()
        if now - self.last < self.every_s and self.done < self.total:
            return
        self.last = now
        rate = (self.done - self.start_done) / max(now - self.began, 1e-9)
        eta = (self.total - self.done) / rate if rate else float("inf")
        print(
            f"sweep: {self.done}/{self.total} episodes ({100 * self.done / self.total:.1f}%), "
            f"{rate:.1f} ep/s, ETA {eta / 60:.0f} min",
            flush=True,
        )

    def close(self) -> None:
        pass


def _progress(chunks: list[Chunk], todo: list[Chunk], show: bool):
    from tqdm import tqdm

    total = sum(c.episodes for c in chunks)
    done = total - sum(c.episodes for c in todo)
    if show and not sys.stderr.isatty():
        return _LogLines(total, done)
    return tqdm(total=total, initial=done, unit="ep", desc="sweep", disable=not show)


def _run_pool(
    todo: list[Any],
    workers: int,
    finished: Callable[[Any, Any], None],
    task: Callable[[Any], Any] | None = None,
):
    """``task(item)`` (default ``run_chunk``) for every item in a pool of spawned processes,
    ``finished(item, result)`` in the driver as each one ends."""
    task = task or run_chunk
    # spawn, not fork: numba and torch hold threads a fork would copy half-made.
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        workers, mp_context=context, initializer=_init_worker, initargs=(os.getpid(),)
    )
    futures = {pool.submit(task, chunk): chunk for chunk in todo}
    try:
        for future in as_completed(futures):
            finished(futures[future], future.result())
    except BaseException:
        # Ctrl-C, SIGTERM or a failed chunk: the finished chunks are on disk already; stop
        # the workers now rather than wait for chunks whose results would be thrown away.
        _stop_workers(pool)
        raise
    pool.shutdown(wait=True)


def _stop_workers(pool: ProcessPoolExecutor, grace_s: float = 2.0) -> None:
    """Terminate a pool's worker processes and release the pool without waiting on them."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + grace_s
    for process in processes:
        process.join(max(deadline - time.monotonic(), 0.0))
        if process.is_alive():
            process.kill()
            process.join(1.0)


def _run_ray(
    todo: list[Any],
    workers: int,
    address: str | None,
    finished: Callable[[Any, Any], None],
    task: Callable[[Any], Any] | None = None,
) -> None:
    """As ``_run_pool``, as Ray tasks (a local runtime of ``workers`` CPUs, or a cluster)."""
    task = task or run_chunk
    try:
        import ray
    except ImportError as err:
        raise ValueError(
            "the ray backend needs Ray: pip install 'mrpp-bench[ray]' (or use --backend local)"
        ) from err
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None and not os.environ.get("RAY_ADDRESS"):
            kwargs["num_cpus"] = workers  # a local runtime the size of --workers
        ray.init(address=address, **kwargs)
    try:
        remote = ray.remote(num_cpus=1)(task)
        refs = {remote.remote(chunk): chunk for chunk in todo}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            finished(refs[ready[0]], ray.get(ready[0]))
    finally:
        if started_here:
            ray.shutdown()


# -- reading -------------------------------------------------------------------------------------


def read_results(
    out: str | Path, columns: list[str] | None = None
) -> tuple[pa.Table, dict[str, Any]]:
    """Every finished chunk of a results folder as one table, and the manifest (its
    ``chunks`` narrowed to the files read).

    Files that are not listed in the manifest, or whose hash differs from it, are not read.
    ``columns`` reads only those (a full sweep has millions of rows); a file written before a
    column existed gives nulls in it.
    """
    out = Path(out)
    manifest = read_manifest(out)
    tables = []
    verified = {}
    for key in sorted(manifest["chunks"]):
        entry = manifest["chunks"][key]
        path = out / entry["file"]
        if not path.is_file() or _sha256(path) != entry["sha256"]:
            continue
        verified[key] = entry
        present = columns
        if columns is not None:  # files of earlier versions lack the newer columns
            names = set(pq.read_schema(path).names)
            present = [c for c in columns if c in names]
        tables.append(pq.read_table(path, columns=present).replace_schema_metadata(None))
    manifest = manifest | {"chunks": verified}  # what was read: the report counts these
    if not tables:
        return pa.table({}), manifest
    return pa.concat_tables(tables, promote_options="default"), manifest


# -- recordings ---------------------------------------------------------------------------------


def write_recordings(experiment: Experiment, size: str, out: Path) -> list[Path]:
    """The first ``record_episodes`` (map, run) episodes of each env, every method side by
    side, as Rerun recordings in ``out/recordings`` (skipped where the file exists)."""
    from mrpp_bench.experiments.runner import run_methods
    from mrpp_bench.recording.rerun_recording import write_recording

    chosen = experiment.size(size)
    keys = [
        (experiment.base_seed + m, run) for m in range(chosen.maps) for run in range(chosen.runs)
    ][: experiment.record_episodes]
    written = []
    methods = None  # loaded once, when the first recording is missing
    for k, entry in enumerate(experiment.envs):
        for map_seed, run in keys:
            slug = entry.id.replace("/", "_")
            path = out / "recordings" / f"e{k:02d}-{slug}-map{map_seed}-run{run}.rrd"
            written.append(path)
            if path.exists():
                continue
            if methods is None:
                methods = {
                    label: load_method(_absolute_spec(spec, experiment))
                    for label, spec in experiment.methods
                }
            obstacles, results = run_methods(
                entry.id,
                run,
                methods,
                entry.override_dict,
                options={"map_seed": map_seed},
                policy_seed=policy_seed(map_seed, run),
            )
            traces = {label: r.trace for label, r in results.items()}
            write_recording(path, entry.id, run, obstacles, traces)
    return written
