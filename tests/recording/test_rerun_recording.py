"""Recordings read back headlessly, determinism, and zero cost when off."""

from __future__ import annotations

import itertools
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from mrpp_bench.baselines import make_policy
from mrpp_bench.cli import main
from mrpp_bench.core.metrics import search_area_by_step
from mrpp_bench.experiments.runner import run_episode, run_methods
from mrpp_bench.recording.rerun_recording import (
    APPLICATION_ID,
    recording_id,
    write_recording,
)

ENV_ID = "mrpp/PaperDynamic-v0"
SEED = 3
METHODS = ["astar", "dstar_lite"]


@pytest.fixture(scope="module")
def episodes():
    return run_methods(ENV_ID, SEED, METHODS)


@pytest.fixture(scope="module")
def recording(episodes, tmp_path_factory):
    obstacles, results = episodes
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    write_recording(path, ENV_ID, SEED, obstacles, {m: r.trace for m, r in results.items()})
    return path


def chunks_by_entity(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches, name: str) -> list:
    values = []
    for batch in batches:
        if name in batch.schema.names:
            values.extend(batch.column(name).to_pylist())
    return values


def test_ids(recording):
    (entry,) = RrdReader(recording).recordings()
    assert entry.application_id == APPLICATION_ID
    assert entry.recording_id == recording_id(ENV_ID, SEED) == "mrpp/PaperDynamic-v0@seed=3"


def test_steps_final_positions_search_area_and_map(recording, episodes):
    obstacles, results = episodes
    chunks = chunks_by_entity(recording)
    for method, result in results.items():
        trace = result.trace
        # Steps: the obstacles are logged at every step 0..T.
        steps = column(chunks[f"/{method}/obstacles"], "step")
        assert sorted(steps) == list(range(trace.length + 1))
        for agent, robot in trace.robots.items():
            batches = chunks[f"/{method}/robots/{agent}"]
            rows = sorted(
                zip(column(batches, "step"), column(batches, "Points2D:positions"), strict=True)
            )
            last_step, last_points = rows[-1]
            row, col = robot.cells[-1]
            assert last_step == len(robot.cells) - 1
            assert last_points == [[col + 0.5, row + 0.5]]
            assert column(batches, "Points2D:labels")[-1] == [agent]
        boxes = column(chunks[f"/{method}/search/new"], "Boxes2D:centers")
        assert sum(len(b) for b in boxes if b) == result.episode.search_range
        assert sum(len(c) for c in search_area_by_step(trace)) == result.episode.search_range
    (buffer,) = column(chunks["/map"], "SegmentationImage:buffer")
    assert bytes(buffer[0]) == np.asarray(obstacles, dtype=np.uint8).tobytes()


def rrd_compare(a: Path, b: Path) -> int:
    binary = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    done = subprocess.run([binary, "rrd", "compare", str(a), str(b)], capture_output=True)
    return done.returncode


def contents(path: Path) -> list:
    """Every logged row (entity, static flag, values without the random row ids), in a stable
    order: the same whatever the chunks' batching (Rerun batches rows by timing)."""
    out = []
    for chunk in RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        keep = [n for n in batch.schema.names if not n.startswith("rerun.controls")]
        for row in batch.select(keep).to_pylist():
            out.append((chunk.entity_path, chunk.is_static, sorted(row.items())))
    return sorted(out, key=repr)


def test_recording_twice_gives_the_same_contents(recording, tmp_path):
    again = tmp_path / "again.rrd"
    # Replay the episodes from scratch: same env id and seed, same contents.
    obstacles2, results2 = run_methods(ENV_ID, SEED, METHODS)
    write_recording(again, ENV_ID, SEED, obstacles2, {m: r.trace for m, r in results2.items()})
    assert contents(again) == contents(recording)
    assert rrd_compare(recording, again) == 0
    other = tmp_path / "other.rrd"
    obstacles3, results3 = run_methods(ENV_ID, SEED + 1, METHODS)
    write_recording(other, ENV_ID, SEED, obstacles3, {m: r.trace for m, r in results3.items()})
    assert contents(other) != contents(recording)
    assert rrd_compare(recording, other) != 0


class CallCounter:
    def __init__(self, monkeypatch):
        self.calls = 0
        for name in ("log", "send_columns", "save"):
            original = getattr(rr.RecordingStream, name)

            def counted(*args, _original=original, **kwargs):
                self.calls += 1
                return _original(*args, **kwargs)

            monkeypatch.setattr(rr.RecordingStream, name, counted)


def test_disabled_recording_does_no_rerun_work(monkeypatch, tmp_path, capsys):
    counter = CallCounter(monkeypatch)
    result = run_episode(ENV_ID, make_policy("astar"), SEED)
    assert result.trace.moving == []  # nothing kept for a recording that is off
    args = ["eval", "--env", ENV_ID, "--method", "astar", "--episodes", "2"]
    assert main([*args, "--out", str(tmp_path / "r.parquet")]) == 0
    assert counter.calls == 0
    assert not list(tmp_path.rglob("*.rrd"))
    # Switched on, the same command records (so the counter does see Rerun calls).
    assert main([*args, "--record-first", "1", "--record-dir", str(tmp_path / "recs")]) == 0
    assert counter.calls > 0
    assert [p.name for p in (tmp_path / "recs").iterdir()] == [
        "mrpp_PaperDynamic-v0-seed0-astar.rrd"
    ]
    capsys.readouterr()


def test_record_command_and_bad_paths(tmp_path, capsys):
    out = tmp_path / "run.rrd"
    assert (
        main(["record", "--env", ENV_ID, "--seed", "1", "--methods", "astar", "-o", str(out)]) == 0
    )
    assert out.stat().st_size > 0
    assert main(["record", "--env", ENV_ID, "--methods", "astar", "-o", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["record", "--env", ENV_ID, "--methods", "astar,dqn:x.pt", "-o", str(out)]) == 2
    assert "checkpoint x.pt does not exist" in capsys.readouterr().err
    blocked = tmp_path / "file"
    blocked.write_text("")
    args = ["eval", "--env", ENV_ID, "--method", "astar", "--episodes", "300"]
    assert main([*args, "--record-first", "1", "--record-dir", str(blocked)]) == 2
    assert "is a file" in capsys.readouterr().err


def test_figure_command(tmp_path, capsys):
    out = tmp_path / "fig.png"
    args = ["figure", "--env", "mrpp/PaperStatic-v0", "--seed", "2", "--methods", "astar,random"]
    assert main([*args, "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()


def test_lifelong_goals_follow_each_arrival(tmp_path):
    env_id = "mrpp/LifelongRandom-32x32-16r-v0"
    obstacles, results = run_methods(env_id, 1, ["pibt"], overrides={"max_steps": 60})
    path = tmp_path / "lifelong.rrd"
    write_recording(path, env_id, 1, obstacles, {m: r.trace for m, r in results.items()})
    chunks = chunks_by_entity(path)
    assert "/goals" not in chunks  # first goals only would mislead
    trace = results["pibt"].trace
    changed = 0
    for agent, robot in trace.robots.items():
        batches = chunks[f"/pibt/goals/{agent}"]
        rows = sorted(zip(column(batches, "step"), column(batches, "Boxes2D:centers"), strict=True))
        assert [step for step, _ in rows] == list(range(trace.length + 1))
        drawn = [(int(c[0][1] - 0.5), int(c[0][0] - 0.5)) for _, c in rows]
        assert drawn == robot.goal_cells
        changed += sum(a != b for a, b in itertools.pairwise(drawn))
    assert changed == sum(r.goals_reached for r in trace.robots.values()) > 0
