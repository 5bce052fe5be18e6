"""Sweeps: the same (map seed, run) episodes for every method, chunked, resumable, any backend."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

import mrpp_bench
from mrpp_bench.agents.policy import DQNPolicy
from mrpp_bench.baselines.base import Policy
from mrpp_bench.envs.mrpp_env import MultiRobotGridEnv
from mrpp_bench.experiments import sweep as sweep_module
from mrpp_bench.experiments.runner import run_episode
from mrpp_bench.experiments.spec import ExperimentError, load_experiment
from mrpp_bench.experiments.sweep import (
    CHUNK_DIR,
    MANIFEST,
    TIMING_COLUMNS,
    chunk_path,
    plan_chunks,
    policy_seed,
    read_manifest,
    read_results,
    run_chunk,
    sweep,
)

ROOT = Path(__file__).resolve().parents[2]
STATIC_CHECKPOINT = ROOT / "checkpoints" / "paper_static_shared.pt"
KEY = ("env_id", "config_hash", "method", "map_seed", "run", "agent")
COMPARED = (
    "reached",
    "steps",
    "path_length",
    "optimal_length",
    "arrival",
    "cells_visited",
    "collisions_wall",
    "collisions_obstacle",
    "collisions_robot",
    "search_range",
    "success",
    "makespan",
    "mean_path_length",
)

PLANNERS = """\
name = "planners"
base_seed = {base_seed}
chunk_episodes = {chunk_episodes}

[[envs]]
id = "mrpp/Random-16x16-4r-v0"

[[envs]]
id = "mrpp/Moving-16x16-4r-v0"
overrides = {{ max_steps = 40 }}

[methods]
astar = "astar"
dstar = "dstar_lite"

[sizes.quick]
maps = 3
runs = 2

[sizes.paper]
maps = 2
runs = 1
"""

STATIC = """\
name = "static"
base_seed = 5
chunk_episodes = {chunk_episodes}

[[envs]]
id = "mrpp/PaperStatic-v0"

[methods]
astar = "astar"
random = "random"
dqn = "dqn:{checkpoint}{option}"

[sizes.quick]
maps = 3
runs = 2
"""

# SlowPolicy: seeded random moves, a few ms per step, so a sweep is slow enough to be killed.
SLOW = """\
name = "slow"
base_seed = 2
chunk_episodes = 1

[[envs]]
id = "mrpp/Random-16x16-4r-v0"
overrides = {{ max_steps = 12 }}

[methods]
slow = "tests.experiments.test_sweep:SlowPolicy"
astar = "astar"

[sizes.quick]
maps = {maps}
runs = 1
"""


class SlowPolicy(Policy):
    """Random moves from the seed ``reset`` gets, slowly (a user's policy, by import path)."""

    name = "slow"

    def reset(self, env, observations, infos, seed=None):
        super().reset(env, observations, infos, seed)
        self.rng = np.random.default_rng(seed)

    def act(self, observations, infos):
        time.sleep(0.015)
        return {agent: int(self.rng.integers(0, 5)) for agent in self.env.agents}


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def planners(tmp_path: Path, name: str = "planners.toml", base_seed: int = 5, chunk_episodes=2):
    text = PLANNERS.format(base_seed=base_seed, chunk_episodes=chunk_episodes)
    return load_experiment(write(tmp_path, text, name))


def static(tmp_path: Path, option: str = "", chunk_episodes: int = 2):
    text = STATIC.format(checkpoint=STATIC_CHECKPOINT, option=option, chunk_episodes=chunk_episodes)
    return load_experiment(write(tmp_path, text, "static.toml"))


def run(experiment, out: Path, **kwargs):
    kwargs = {"workers": 1, "progress": False, "record": False, **kwargs}
    return sweep(experiment, out=out, **kwargs)


def _cell(value):
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return value


def canonical(table: pa.Table) -> list[tuple]:
    """The rows without wall times, sorted by the key, as comparable tuples (NaN == NaN)."""
    names = sorted(c for c in table.column_names if c not in TIMING_COLUMNS)
    rows = [tuple((n, _cell(row[n])) for n in names) for row in table.to_pylist()]
    position = {n: k for k, n in enumerate(names)}
    return sorted(rows, key=lambda r: tuple(r[position[k]][1] for k in KEY))


def keys(table: pa.Table) -> list[tuple]:
    return list(zip(*(table[k].to_pylist() for k in KEY), strict=True))


# -- the protocol ---------------------------------------------------------------------------------


def test_plan_chunks_covers_every_env_method_and_map_once(tmp_path):
    experiment = planners(tmp_path, chunk_episodes=5)  # 5 // 2 runs: two maps per chunk
    chunks = plan_chunks(experiment, "quick")
    assert len({c.key for c in chunks}) == len(chunks) == 2 * 2 * 2  # envs x methods x blocks
    by_group = defaultdict(list)
    for c in chunks:
        by_group[(c.env_index, c.method)].extend(c.episode_keys())
        assert c.base_seed == 5 and c.runs == 2
    assert set(by_group) == {(e, m) for e in (0, 1) for m in ("astar", "dstar")}
    expected = [(5 + m, r) for m in range(3) for r in range(2)]
    assert all(episodes == expected for episodes in by_group.values())
    assert sorted(c.episodes for c in chunks) == [2] * 4 + [4] * 4
    # Block by block, every method of a block together: a sweep stopped part-way holds pairs.
    for k in range(0, len(chunks), 2):
        block = chunks[k : k + 2]
        assert {c.method for c in block} == {"astar", "dstar"}
        assert len({(c.env_index, c.map_start, c.map_stop) for c in block}) == 1
    # Fewer episodes per file than runs: one map per chunk, never half a map.
    small = plan_chunks(planners(tmp_path, "small.toml", chunk_episodes=1), "paper")
    assert [c.map_stop - c.map_start for c in small] == [1] * len(small) and len(small) == 8


def test_policy_seed_differs_on_every_map_and_run():
    seeds = {policy_seed(m, r) for m in range(20) for r in range(20)}
    assert len(seeds) == 400
    assert policy_seed(3, 4) == policy_seed(3, 4) != policy_seed(4, 3)
    assert all(isinstance(s, int) and s >= 0 for s in seeds)


def test_every_method_plays_the_same_map_seed_and_run_episodes(tmp_path, monkeypatch):
    experiment = static(tmp_path)
    seen: dict[str, dict] = defaultdict(dict)
    playing: list[str] = []
    original_chunk, original_reset = sweep_module.run_chunk, MultiRobotGridEnv.reset

    def spy_chunk(chunk):
        playing.append(chunk.method)
        try:
            return original_chunk(chunk)
        finally:
            playing.pop()

    def spy_reset(self, seed=None, options=None):
        obs, infos = original_reset(self, seed, options)
        if playing:
            key = (options["map_seed"], seed)
            layout = [info["cell"] for info in infos.values()], self.state().tobytes()
            assert seen[playing[-1]].setdefault(key, layout) == layout
        return obs, infos

    monkeypatch.setattr(sweep_module, "run_chunk", spy_chunk)
    monkeypatch.setattr(MultiRobotGridEnv, "reset", spy_reset)
    run(experiment, tmp_path / "out")
    monkeypatch.undo()

    episodes = [(5 + m, r) for m in range(3) for r in range(2)]
    assert set(seen) == {"astar", "random", "dqn"}
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    for map_seed, r in episodes:
        _, infos = env.reset(seed=r, options={"map_seed": map_seed})
        expected = [info["cell"] for info in infos.values()], env.state().tobytes()
        for method in seen:
            assert seen[method][(map_seed, r)] == expected, (method, map_seed, r)
    assert all(set(s) == set(episodes) for s in seen.values())

    # The rows say the same: per robot the same L*, per episode the same static map.
    rows, _ = read_results(tmp_path / "out")
    per_robot = defaultdict(set)
    per_map = defaultdict(set)
    for row in rows.to_pylist():
        per_robot[(row["map_seed"], row["run"], row["agent"])].add(row["optimal_length"])
        per_map[(row["map_seed"], row["run"])].add(row["map_static_cells"])
    assert len(per_robot) == 6 * 4 and all(len(v) == 1 for v in per_robot.values())
    assert all(len(v) == 1 for v in per_map.values())
    for map_seed, r in episodes:
        _, infos = env.reset(seed=r, options={"map_seed": map_seed})
        assert per_map[(map_seed, r)] == {int(np.count_nonzero(env.state()[0]))}
        for agent, info in infos.items():
            assert per_robot[(map_seed, r, agent)] == {info["optimal_length"]}
    # Different maps (and runs) really are different episodes.
    assert len({next(iter(v)) for v in per_map.values()}) > 1


def test_rows_are_unique_on_the_key_and_complete(tmp_path):
    outcome = run(planners(tmp_path), tmp_path / "out")
    rows, manifest = read_results(tmp_path / "out")
    assert rows.num_rows == 2 * 3 * 2 * 4 * 2  # envs x maps x runs x robots x methods
    assert len(set(keys(rows))) == rows.num_rows
    assert outcome.chunks_total == outcome.chunks_run == len(manifest["chunks"]) == 12
    assert outcome.episodes == 2 * 2 * 3 * 2
    assert set(rows["map_seed"].to_pylist()) == {5, 6, 7}
    assert rows["seed"].to_pylist() == rows["run"].to_pylist()
    assert set(rows["method"].to_pylist()) == {"astar", "dstar"}
    hashes = {env["id"]: env["config_hash"] for env in manifest["envs"]}
    for env_id, config_hash in zip(
        rows["env_id"].to_pylist(), rows["config_hash"].to_pylist(), strict=True
    ):
        assert hashes[env_id] == config_hash
    moving = mrpp_bench.make("mrpp/Moving-16x16-4r-v0", max_steps=40).config.config_hash()
    assert hashes["mrpp/Moving-16x16-4r-v0"] == moving


def test_the_manifest_lists_every_chunk_with_its_hash(tmp_path):
    out = tmp_path / "out"
    experiment = planners(tmp_path)
    run(experiment, out)
    manifest = read_manifest(out)
    assert manifest["fingerprint"] == experiment.fingerprint()
    assert (manifest["size"], manifest["maps"], manifest["runs"]) == ("quick", 3, 2)
    assert manifest["chunks_total"] == 12 and manifest["episodes_total"] == 24
    assert manifest["version"] == mrpp_bench.__version__
    assert manifest["methods"] == {"astar": {"spec": "astar"}, "dstar": {"spec": "dstar_lite"}}
    assert [e["overrides"] for e in manifest["envs"]] == [{}, {"max_steps": 40}]
    files = sorted(p.name for p in (out / CHUNK_DIR).iterdir())
    assert files == sorted(Path(c["file"]).name for c in manifest["chunks"].values())
    for chunk in plan_chunks(experiment, "quick"):
        entry = manifest["chunks"][chunk.key]
        path = chunk_path(out, chunk)
        assert entry["file"] == f"{CHUNK_DIR}/{path.name}"
        assert entry["sha256"] == sweep_module._sha256(path)
        assert entry["rows"] == pq.read_metadata(path).num_rows == chunk.episodes * 4
        assert entry["episodes"] == chunk.episodes
        table = pq.read_table(path)
        assert set(table["method"].to_pylist()) == {chunk.method}
        assert set(table["env_id"].to_pylist()) == {chunk.env_id}
    with pytest.raises(FileNotFoundError, match="holds no sweep results"):
        read_manifest(tmp_path)


def test_run_chunk_plays_its_maps_and_runs_in_order(tmp_path):
    chunk = plan_chunks(planners(tmp_path, chunk_episodes=4), "quick")[0]
    table = run_chunk(chunk)
    assert [
        (m, r) for m, r in zip(table["map_seed"].to_pylist(), table["run"].to_pylist(), strict=True)
    ][::4] == list(chunk.episode_keys())
    assert table["agent"].to_pylist()[:4] == [f"robot_{i}" for i in range(4)]


# -- backends -------------------------------------------------------------------------------------


def test_one_worker_and_a_process_pool_give_the_same_rows(tmp_path):
    experiment = planners(tmp_path)
    run(experiment, tmp_path / "one", workers=1)
    outcome = run(experiment, tmp_path / "pool", workers=2)
    assert outcome.chunks_run == 12
    one, _ = read_results(tmp_path / "one")
    pool, _ = read_results(tmp_path / "pool")
    assert one.num_rows == pool.num_rows == 96
    assert canonical(one) == canonical(pool)
    # Only the timing columns differ, and they were measured.
    assert set(one.column_names) == set(pool.column_names) >= set(TIMING_COLUMNS)


def test_a_local_ray_runtime_gives_the_rows_of_the_local_backend(tmp_path):
    experiment = planners(tmp_path)
    run(experiment, tmp_path / "local")
    began = time.perf_counter()
    outcome = run(experiment, tmp_path / "ray", backend="ray", workers=2)
    assert time.perf_counter() - began < 120
    assert outcome.chunks_run == 12
    local, _ = read_results(tmp_path / "local")
    ray_rows, _ = read_results(tmp_path / "ray")
    assert local.num_rows == ray_rows.num_rows == 96
    assert canonical(local) == canonical(ray_rows)


def test_bad_backend_and_workers_are_refused(tmp_path):
    experiment = planners(tmp_path)
    with pytest.raises(ValueError, match="unknown backend 'dask'"):
        run(experiment, tmp_path / "a", backend="dask")
    with pytest.raises(ValueError, match="workers must be >= 1"):
        run(experiment, tmp_path / "b", workers=0)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


# -- resume ---------------------------------------------------------------------------------------


def test_a_sweep_killed_with_sigkill_resumes_to_the_rows_of_an_uninterrupted_one(tmp_path):
    maps = 12
    path = write(tmp_path, SLOW.format(maps=maps), "slow.toml")
    experiment = load_experiment(path)
    out = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "mrpp_bench.cli",
        "sweep",
        str(path),
        "--out",
        str(out),
        "--workers",
        "1",
        "--no-record",
        "--no-report",
    ]
    proc = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=os.environ
    )
    try:
        deadline = time.monotonic() + 120
        while not list((out / CHUNK_DIR).glob("*.parquet")):
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no chunk was written in 120 s"
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL  # killed, not finished
    written = list((out / CHUNK_DIR).glob("*.parquet"))
    assert 1 <= len(written) < 2 * maps
    # A write cut short leaves a temporary file behind.
    (out / CHUNK_DIR / ".e00-half-written.parquet.tmp").write_bytes(b"PAR1 half a file")

    outcome = run(experiment, out, resume=True)
    assert outcome.chunks_total == 2 * maps
    assert outcome.chunks_reused == len(written)  # renamed files are whole, listed or not
    assert outcome.chunks_run == outcome.chunks_total - outcome.chunks_reused
    assert outcome.chunks_run >= 1
    assert not list((out / CHUNK_DIR).glob("*.tmp"))
    resumed, manifest = read_results(out)
    assert len(manifest["chunks"]) == 2 * maps

    fresh = run(experiment, tmp_path / "fresh")
    assert fresh.chunks_run == 2 * maps
    whole, _ = read_results(tmp_path / "fresh")
    assert resumed.num_rows == whole.num_rows == 2 * maps * 4
    assert len(set(keys(resumed))) == resumed.num_rows
    assert canonical(resumed) == canonical(whole)
    # The policy played with its own seeded moves (not all waits), so the seed mattered.
    assert sum(resumed["path_length"].to_pylist()) > 0


def test_a_folder_with_results_needs_resume(tmp_path):
    experiment = planners(tmp_path)
    out = tmp_path / "out"
    run(experiment, out)
    before = (out / MANIFEST).read_bytes()
    with pytest.raises(ExperimentError, match="already holds sweep results; add --resume"):
        run(experiment, out)
    assert (out / MANIFEST).read_bytes() == before
    again = run(experiment, out, resume=True)  # a finished sweep: nothing to play
    assert (again.chunks_run, again.chunks_reused) == (0, 12)


def _other_file(tmp_path: Path, **kwargs):
    # The same file name in another folder: the same default output_dir.
    folder = tmp_path / f"other{len(list(tmp_path.glob('other*')))}"
    folder.mkdir()
    return planners(folder, **kwargs)


def test_resume_refuses_another_experiment_naming_the_field(tmp_path):
    out = tmp_path / "out"
    run(planners(tmp_path), out)
    before = (out / MANIFEST).read_bytes()
    with pytest.raises(
        ExperimentError, match=r"another experiment \(fields that differ: .*base_seed"
    ):
        run(_other_file(tmp_path, base_seed=6), out, resume=True)
    with pytest.raises(ExperimentError, match=r"fields that differ: .*chunk_episodes"):
        run(_other_file(tmp_path, chunk_episodes=4), out, resume=True)
    assert (out / MANIFEST).read_bytes() == before
    # The same experiment from another copy of the file resumes.
    assert run(_other_file(tmp_path), out, resume=True).chunks_reused == 12


def test_resume_names_only_the_fields_that_changed(tmp_path):
    out = tmp_path / "out"
    run(planners(tmp_path), out)
    with pytest.raises(ExperimentError) as raised:
        run(_other_file(tmp_path, base_seed=6), out, resume=True)
    assert "(fields that differ: base_seed)" in str(raised.value), str(raised.value)


def test_resume_refuses_another_size(tmp_path):
    out = tmp_path / "out"
    experiment = planners(tmp_path)
    run(experiment, out)
    with pytest.raises(ExperimentError, match=r"holds the 'quick' size.*--size quick"):
        run(experiment, out, size="paper", resume=True)


def test_a_folder_without_a_manifest_that_is_not_empty_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ExperimentError, match="not empty and holds no sweep"):
        run(planners(tmp_path), out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_a_chunk_changed_after_writing_is_played_again(tmp_path):
    out = tmp_path / "out"
    experiment = planners(tmp_path)
    run(experiment, out)
    original, _ = read_results(out)
    chunk = plan_chunks(experiment, "quick")[3]
    path = chunk_path(out, chunk)
    table = pq.read_table(path)
    steps = table["steps"].to_pylist()
    forged = table.set_column(
        table.column_names.index("steps"), "steps", pa.array([s + 1 for s in steps])
    )
    pq.write_table(forged, path)
    # A changed file is not read ...
    partial, _ = read_results(out)
    assert partial.num_rows == original.num_rows - table.num_rows
    # ... and resume plays that chunk, only that one, again.
    outcome = run(experiment, out, resume=True)
    assert (outcome.chunks_run, outcome.chunks_reused) == (1, 11)
    assert pq.read_table(path)["steps"].to_pylist() == steps
    again, manifest = read_results(out)
    assert canonical(again) == canonical(original)
    assert manifest["chunks"][chunk.key]["sha256"] == sweep_module._sha256(path)


def test_a_whole_chunk_missing_from_the_manifest_is_kept_and_a_broken_one_replayed(tmp_path):
    # A run stopped between a chunk's rename and the manifest's rewrite.
    out = tmp_path / "out"
    experiment = planners(tmp_path)
    run(experiment, out)
    original, _ = read_results(out)
    chunks = plan_chunks(experiment, "quick")
    manifest = json.loads((out / MANIFEST).read_text())
    del manifest["chunks"][chunks[0].key]
    del manifest["chunks"][chunks[1].key]
    (out / MANIFEST).write_text(json.dumps(manifest))
    chunk_path(out, chunks[1]).write_bytes(b"not parquet")
    outcome = run(experiment, out, resume=True)
    assert (outcome.chunks_run, outcome.chunks_reused) == (1, 11)
    again, manifest = read_results(out)
    assert len(manifest["chunks"]) == 12
    assert canonical(again) == canonical(original)


def test_resume_removes_a_half_written_manifest(tmp_path):
    out = tmp_path / "out"
    experiment = planners(tmp_path)
    run(experiment, out)
    (out / ".manifest.json.k1ll3d.tmp").write_text('{"chunks": {')
    run(experiment, out, resume=True)
    assert not list(out.rglob("*.tmp"))


def test_a_sweep_killed_while_writing_its_first_manifest_can_resume(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / ".manifest.json.k1ll3d.tmp").write_text('{"chunks": {')
    outcome = run(planners(tmp_path), out, resume=True)
    assert outcome.chunks_run == 12


def _console_script() -> str:
    script = Path(sys.executable).parent / "mrpp-bench"
    return str(script) if script.is_file() else shutil.which("mrpp-bench")


def test_the_sweep_command_loads_a_users_policy_from_the_current_folder(tmp_path):
    script = _console_script()
    if script is None:
        pytest.skip("no mrpp-bench script")
    (tmp_path / "sweep_user_policy_mod.py").write_text(
        "from mrpp_bench.baselines.base import Policy\n\n\n"
        "class Wait(Policy):\n"
        "    def act(self, observations, infos):\n"
        "        return {agent: 0 for agent in self.env.agents}\n"
    )
    (tmp_path / "exp.toml").write_text(
        '[[envs]]\nid = "mrpp/Random-16x16-4r-v0"\n\n[methods]\nwait = "sweep_user_policy_mod:Wait"'
        "\n\n[sizes.quick]\nmaps = 1\nruns = 1\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(
        [
            script,
            "sweep",
            "exp.toml",
            "--out",
            "out",
            "--workers",
            "1",
            "--no-record",
            "--no-report",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / MANIFEST).is_file()


# -- learned policies in lockstep -----------------------------------------------------------------


@pytest.mark.parametrize("lockstep", [64, 4])
@pytest.mark.parametrize("option", ["", "@eps=0.05"])
def test_dqn_in_lockstep_plays_as_one_episode_at_a_time(
    tmp_path, monkeypatch, dqn_batches, option, lockstep
):
    monkeypatch.setattr(sweep_module, "LOCKSTEP_EPISODES", lockstep)
    experiment = static(tmp_path, option, chunk_episodes=6)  # one chunk of 6 episodes
    run(experiment, tmp_path / "out")
    assert max(dqn_batches) == min(lockstep, 6)  # episodes were batched
    rows, _ = read_results(tmp_path / "out")
    dqn = rows.filter(pc.equal(rows["method"], "dqn"))
    assert dqn.num_rows == 6 * 4

    epsilon = 0.05 if option else 0.0
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    expected = []
    for map_seed in (5, 6, 7):
        for r in (0, 1):
            policy = DQNPolicy.load(STATIC_CHECKPOINT, epsilon=epsilon)
            result = run_episode(
                env, policy, r, options={"map_seed": map_seed}, policy_seed=policy_seed(map_seed, r)
            )
            for row in result.rows():
                expected.append((map_seed, r, row["agent"], *(row[c] for c in COMPARED)))
    got = [
        (row["map_seed"], row["run"], row["agent"], *(row[c] for c in COMPARED))
        for row in dqn.to_pylist()
    ]
    assert [tuple(map(_cell, g)) for g in sorted(got)] == [
        tuple(map(_cell, e)) for e in sorted(expected)
    ]
    assert len({g[3:] for g in got}) > 1  # the episodes are not all alike


def test_exploration_changes_the_dqn_episodes(tmp_path):
    greedy_dir, noisy_dir = tmp_path / "greedy", tmp_path / "noisy"
    (greedy_dir / "f").mkdir(parents=True)
    (noisy_dir / "f").mkdir(parents=True)
    run(static(greedy_dir / "f"), greedy_dir / "out")
    run(static(noisy_dir / "f", "@eps=0.05"), noisy_dir / "out")
    greedy, _ = read_results(greedy_dir / "out")
    noisy, _ = read_results(noisy_dir / "out")

    def dqn_paths(table):
        return [
            (row["map_seed"], row["run"], row["agent"], row["path_length"], row["steps"])
            for row in table.to_pylist()
            if row["method"] == "dqn"
        ]

    assert sorted(dqn_paths(greedy)) != sorted(dqn_paths(noisy))
    astar = [canonical(t.filter(pc.equal(t["method"], "astar"))) for t in (greedy, noisy)]
    assert astar[0] == astar[1]  # the planner's episodes do not depend on the other methods


def test_resume_refuses_a_size_whose_maps_or_runs_changed(tmp_path):
    out = tmp_path / "out"
    run(planners(tmp_path), out)
    changed = tmp_path / "changed"
    changed.mkdir()
    text = PLANNERS.format(base_seed=5, chunk_episodes=2).replace("runs = 2", "runs = 3", 1)
    experiment = load_experiment(write(changed, text, "planners.toml"))
    with pytest.raises(ExperimentError, match=r"holds 3 maps x 2 runs.*runs = 3.*another --out"):
        run(experiment, out, resume=True)


def test_resume_refuses_a_changed_checkpoint(tmp_path):
    checkpoint = tmp_path / "mine.pt"
    shutil.copy(STATIC_CHECKPOINT, checkpoint)
    text = STATIC.format(checkpoint=checkpoint, option="", chunk_episodes=6)
    path = write(tmp_path, text.replace("maps = 3", "maps = 1"), "static.toml")
    out = tmp_path / "out"
    run(load_experiment(path), out)
    with checkpoint.open("ab") as f:
        f.write(b"\0")  # another file (torch reads past trailing bytes)
    with pytest.raises(ExperimentError, match=r"another checkpoint for method 'dqn'"):
        run(load_experiment(path), out, resume=True)


def test_two_envs_that_resolve_to_one_config_are_refused(tmp_path):
    text = PLANNERS.format(base_seed=5, chunk_episodes=2).replace(
        'id = "mrpp/Moving-16x16-4r-v0"\noverrides = { max_steps = 40 }',
        'id = "mrpp/Random-16x16-4r-v0"\noverrides = { num_robots = 4 }',
    )
    assert "num_robots = 4" in text
    with pytest.raises(
        ExperimentError, match=r"envs\[1\]: resolves to the same config as envs\[0\]"
    ):
        run(load_experiment(write(tmp_path, text)), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_toml_arrays_in_overrides_are_tuples(tmp_path):
    text = PLANNERS.format(base_seed=5, chunk_episodes=2).replace(
        "overrides = { max_steps = 40 }", "overrides = { max_steps = 40, num_moving = [1, 2] }"
    )
    experiment = load_experiment(write(tmp_path, text))
    assert dict(experiment.envs[1].overrides)["num_moving"] == (1, 2)
    outcome = run(experiment, tmp_path / "out")
    assert outcome.chunks_run == outcome.chunks_total


def test_resume_lists_a_whole_chunk_the_manifest_missed(tmp_path):
    # A sweep killed between a chunk's rename and the manifest write leaves a whole file the
    # manifest does not list: resume keeps it (not played again) and writes it to the manifest.
    out = tmp_path / "out"
    experiment = planners(tmp_path)
    run(experiment, out)
    manifest = json.loads((out / MANIFEST).read_text())
    key, entry = next(iter(manifest["chunks"].items()))
    del manifest["chunks"][key]
    (out / MANIFEST).write_text(json.dumps(manifest))
    kept = (out / entry["file"]).stat().st_mtime_ns
    outcome = run(experiment, out, resume=True)
    assert outcome.chunks_run == 0
    assert (out / entry["file"]).stat().st_mtime_ns == kept
    again = json.loads((out / MANIFEST).read_text())
    assert again["chunks"][key]["sha256"] == entry["sha256"]
    assert again["chunks"][key]["rows"] == entry["rows"]


def test_an_interrupt_while_a_chunk_is_recorded_waits_until_the_manifest_lists_it(
    tmp_path, monkeypatch
):
    import os
    import signal

    from mrpp_bench.experiments import sweep as sweep_module

    out = tmp_path / "out"
    experiment = planners(tmp_path)
    writes = []
    real_write = sweep_module._write_json

    def interrupted_write(path, data):
        writes.append(len(data.get("chunks", {})))
        if len(writes) == 3:  # the manifest write right after the first chunk's file
            os.kill(os.getpid(), signal.SIGINT)  # arrives between the file and its entry
        real_write(path, data)

    monkeypatch.setattr(sweep_module, "_write_json", interrupted_write)
    # Python's own handler, whatever an earlier test in this process left in place.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            run(experiment, out)
    finally:
        signal.signal(signal.SIGINT, previous)
    manifest = json.loads((out / MANIFEST).read_text())
    on_disk = {p.name for p in (out / "chunks").glob("*.parquet")}
    assert on_disk and on_disk == {Path(c["file"]).name for c in manifest["chunks"].values()}
    assert not list(out.rglob("*.tmp"))
