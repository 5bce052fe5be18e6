"""Ctrl-C (SIGINT to the process group, as a terminal sends it) and SIGTERM on a running sweep:
the workers stop at once, the finished chunks stay, one line says how to resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXPERIMENT = """
name = "interrupted"
description = "a sweep to interrupt"
base_seed = 7000
output_dir = "{out}"
record_episodes = 0
chunk_episodes = 1

[[envs]]
id = "mrpp/Random-16x16-4r-v0"

[methods]
sleepy = "tests.experiments.user_policy:SleepyPolicy"

[sizes.quick]
maps = 8
runs = 1
"""


def group_processes(pgid: int) -> list[str]:
    """Command lines of the live processes of a process group."""
    out = subprocess.run(["ps", "-eo", "pgid=,stat=,args="], capture_output=True, text=True)
    rows = [line.split(None, 2) for line in out.stdout.splitlines()]
    return [r[2] for r in rows if len(r) == 3 and r[0] == str(pgid) and not r[1].startswith("Z")]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_sweep_stops_its_workers_keeps_its_chunks_and_says_how_to_resume(
    tmp_path, signum
):
    out = tmp_path / "out"
    experiment = tmp_path / "interrupted.toml"
    experiment.write_text(EXPERIMENT.format(out=out.as_posix()), encoding="utf-8")
    stderr_path = tmp_path / "stderr.txt"
    with stderr_path.open("w") as stderr:
        sweep = subprocess.Popen(
            [sys.executable, "-m", "mrpp_bench.cli", "sweep", str(experiment), "--workers", "2"],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            start_new_session=True,  # its own process group, as a terminal's job
        )
        try:
            deadline = time.monotonic() + 120
            while not list(out.glob("chunks/*.parquet")) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert list(out.glob("chunks/*.parquet")), "no chunk finished in time"
            time.sleep(1.0)  # the workers are now inside their slow (64 s) chunks
            os.killpg(sweep.pid, signum)
            sent = time.monotonic()
            code = sweep.wait(timeout=30)
            exit_s = time.monotonic() - sent
            # The pool's workers are gone by then (the resource tracker may linger a moment).
            workers = [p for p in group_processes(sweep.pid) if "spawn_main" in p]
        finally:
            if sweep.poll() is None:
                os.killpg(sweep.pid, signal.SIGKILL)
    for _ in range(50):
        if not group_processes(sweep.pid):
            break
        time.sleep(0.1)
    message = stderr_path.read_text()
    assert code == 130
    assert exit_s < 5.0, f"took {exit_s:.1f} s to stop"
    assert workers == []
    assert "Traceback" not in message and "leaked" not in message, message
    assert f"--out {out} --resume" in message
    manifest = json.loads((out / "manifest.json").read_text())
    on_disk = {p.name for p in out.glob("chunks/*.parquet")}
    listed = {Path(c["file"]).name for c in manifest["chunks"].values()}
    assert on_disk == listed and 1 <= len(listed) < 8
    assert not list(out.glob("chunks/*.tmp")) and not list(out.glob("chunks/.*"))
