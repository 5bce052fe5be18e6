"""Ctrl-C on `mrpp-bench train` and `select`: one line (where things stand, what to run next),
exit status 130, no traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from mrpp_bench.agents.dqn import RESUME_FILE

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "experiments" / "train" / "tiny.toml"


def start(args: list[str], stderr_path: Path) -> subprocess.Popen:
    with stderr_path.open("w") as stderr:
        return subprocess.Popen(
            [sys.executable, "-m", "mrpp_bench.cli", *args],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
            start_new_session=True,  # its own process group, as a terminal's job
        )


def interrupt(process: subprocess.Popen) -> int:
    os.killpg(process.pid, signal.SIGINT)
    try:
        return process.wait(timeout=30)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        process.stdout.close()


def test_an_interrupted_training_run_says_where_it_stopped_and_how_to_go_on(tmp_path):
    config = tmp_path / "long.toml"
    text = TINY.read_text().replace("total_frames = 6_400", "total_frames = 640_000")
    config.write_text(text.replace("buffer_frames = 6_400", "buffer_frames = 64_000"))
    out = tmp_path / "run"
    stderr = tmp_path / "stderr.txt"
    process = start(["train", str(config), "--out", str(out)], stderr)
    deadline = time.monotonic() + 240
    while not (out / RESUME_FILE).exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert (out / RESUME_FILE).exists(), "no checkpoint in time"
    time.sleep(1.0)
    assert process.poll() is None, "the run ended before it was interrupted"
    assert interrupt(process) == 130
    message = stderr.read_text()
    assert "Traceback" not in message and "leaked" not in message, message
    lines = [line for line in message.splitlines() if line.startswith("mrpp-bench:")]
    (line,) = lines
    frame = int(line.split("interrupted at frame ")[1].split(";")[0])
    assert frame >= 3200  # past the first evaluation, where the checkpoint was written
    assert f"last checkpoint {out / 'checkpoint.pt'} at frame 3200" in line
    assert f"mrpp-bench train {config} --out {out} --resume" in line


def test_an_interrupted_selection_writes_nothing_and_says_so(trained, tmp_path):
    _, run, _ = trained
    target = tmp_path / "selected.pt"
    stderr = tmp_path / "stderr.txt"
    process = start(["select", str(run), "--episodes", "5000", "--out", str(target)], stderr)
    header = process.stdout.readline()  # printed before the first (slow) point is scored
    assert "frame" in header
    time.sleep(2.0)
    assert interrupt(process) == 130
    message = stderr.read_text()
    assert "Traceback" not in message and "leaked" not in message, message
    (line,) = [line for line in message.splitlines() if line.startswith("mrpp-bench:")]
    assert "select interrupted after scoring" in line and "run the same command again" in line
    assert not target.exists()


def test_an_interrupted_dqn_evaluation_is_one_line(tmp_path):
    # The interrupt lands inside torch and tensordict, which may turn it into another error:
    # still one line and exit status 130.
    stderr = tmp_path / "stderr.txt"
    method = f"dqn:{ROOT / 'checkpoints' / 'paper_static_shared.pt'}"
    process = start(
        ["eval", "--env", "mrpp/PaperStatic-v0", "--method", method, "--episodes", "5000"], stderr
    )
    time.sleep(8.0)  # past the imports, inside the lockstep episodes
    assert process.poll() is None
    assert interrupt(process) == 130
    message = stderr.read_text()
    assert "Traceback" not in message, message
    assert message.strip().splitlines()[-1] == "mrpp-bench: interrupted"
