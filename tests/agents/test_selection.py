"""``reselect`` / ``mrpp-bench select``: a run's snapshots scored again, the best one kept."""

from __future__ import annotations

import csv
import shutil

import pytest
import torch

from mrpp_bench.agents.checkpoint import (
    VALIDATION_SEEDS,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)
from mrpp_bench.agents.config import load_train_config
from mrpp_bench.agents.dqn import SNAPSHOT_DIR, train
from mrpp_bench.agents.policy import DQNPolicy
from mrpp_bench.agents.selection import reselect
from mrpp_bench.cli import main
from mrpp_bench.envs.registration import make
from mrpp_bench.experiments.runner import run_episode
from tests.agents.conftest import TINY

pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested")


def test_scoring_as_training_did_reproduces_its_evaluations(trained, tmp_path):
    config, out, result = trained
    train = config.train
    selection = reselect(out, episodes=train.eval_episodes, out=tmp_path / "sel.pt")
    assert len(selection.rows) == len(result.evaluations) >= 2
    for row, logged in zip(selection.rows, result.evaluations, strict=True):
        assert row["frame"] == logged["frame"]
        assert (row["reached"], row["success"]) == (logged["reached"], logged["success"])
    assert selection.best["score"] == max(row["score"] for row in selection.rows)
    with open(tmp_path / "sel.csv") as handle:
        assert [int(r["frame"]) for r in csv.DictReader(handle)] == [
            row["frame"] for row in selection.rows
        ]


def test_an_averaged_resumed_run_is_scored_as_training_scored_it(tmp_path):
    config = load_train_config(TINY).replace_train(
        total_frames=1920, eval_every=640, eval_episodes=4, average_last=2
    )
    run = tmp_path / "run"
    # Interrupted after one evaluation and resumed: its snapshots hold two total_frames values.
    train(config.replace_train(total_frames=640), run)
    result = train(config, run, resume=True)
    assert load_checkpoint(next((run / SNAPSHOT_DIR).glob("*.pt"))).config.train.total_frames == 640
    selection = reselect(run, episodes=4)  # average: the run's average_last
    assert [row["averaged"] for row in selection.rows] == [1, 2, 2]
    for row, logged in zip(selection.rows, result.evaluations, strict=True):
        assert row["frame"] == logged["frame"]
        assert (row["reached"], row["success"]) == (logged["reached"], logged["success"])
    assert (run / "selected.pt").is_file() and (run / "selected.csv").is_file()


def test_the_kept_network_is_the_mean_of_the_last_snapshots(trained, tmp_path):
    _, out, _ = trained
    selection = reselect(out, average=2, episodes=3, last=1, out=tmp_path / "mean.pt")
    assert [row["averaged"] for row in selection.rows] == [2]
    snapshots = [load_checkpoint(p) for p in sorted((out / SNAPSHOT_DIR).glob("*.pt"))][-2:]
    kept = load_checkpoint(tmp_path / "mean.pt")
    for key, value in kept.state_dict.items():
        if value.is_floating_point():
            expected = (snapshots[0].state_dict[key] + snapshots[1].state_dict[key]) / 2
            assert torch.allclose(value, expected), key
    assert kept.meta["selected_on"] == {
        "episodes": 3,
        "seed": 1_000_000,
        "epsilon": 0.0,
        "points": 1,
    }
    assert kept.meta["eval"]["reached"] == selection.best["reached"]


def test_bad_requests_name_the_problem(trained, tmp_path):
    config, out, _ = trained
    with pytest.raises(ValueError, match="below the run's eval_seed"):
        reselect(out, seed=config.train.eval_seed - 1, episodes=2)
    held_out = config.train.eval_seed + VALIDATION_SEEDS
    with pytest.raises(ValueError, match=f"reach the held-out seeds {held_out}"):
        reselect(out, seed=held_out - 1, episodes=2)
    with pytest.raises(ValueError, match="average must be at least 1"):
        reselect(out, average=0, episodes=2)
    with pytest.raises(ValueError, match="last must be at least 1"):
        reselect(out, last=0, episodes=2)
    with pytest.raises(ValueError, match=r"epsilon must be within \[0, 1\]"):
        reselect(out, epsilon=2.0, episodes=2)
    # The checkpoint path is a .pt file: not the .csv its scores go to, not a folder.
    for out_path in (tmp_path / "scores.csv", tmp_path):
        with pytest.raises(ValueError, match=r"must be a \.pt file path"):
            reselect(out, episodes=2, out=out_path)
    with pytest.raises(CheckpointError, match="give the run folder above it"):
        reselect(tmp_path / SNAPSHOT_DIR, episodes=2)
    with pytest.raises(CheckpointError, match="holds no frames_NNNNNNNN"):
        reselect(tmp_path, episodes=2)
    # Snapshots of two runs in one folder are refused.
    mixed = tmp_path / "mixed"
    shutil.copytree(out / SNAPSHOT_DIR, mixed / SNAPSHOT_DIR)
    other = load_checkpoint(next((out / SNAPSHOT_DIR).glob("*.pt")))
    save_checkpoint(
        mixed / SNAPSHOT_DIR / "frames_99999999.pt",
        other.config.replace_train(seed=7),
        other.signature,
        other.state_dict,
    )
    with pytest.raises(CheckpointError, match="comes from another config"):
        reselect(mixed, episodes=2)


def test_select_command(trained, tmp_path, capsys):
    _, out, _ = trained
    target = tmp_path / "picked.pt"
    status = main(["select", str(out), "--episodes", "3", "--last", "1", "--out", str(target)])
    printed = capsys.readouterr().out
    assert status == 0
    assert f"dqn:{target}" in printed and printed.count("\n") == 3  # header, one row, best
    assert load_checkpoint(target).meta["selected_on"]["episodes"] == 3
    assert main(["select", str(tmp_path / "missing"), "--episodes", "3"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["select", str(out), "--episodes", "3", "--out", str(tmp_path / "x.csv")]) == 2
    assert "must be a .pt file path" in capsys.readouterr().err
    # The kept network plays as a method, as well as the run's own best evaluation says.
    config = load_checkpoint(target).config
    policy = DQNPolicy.load(target)
    env = make(config.env_id, **config.env)
    seeds = range(config.train.eval_seed, config.train.eval_seed + 3)
    rows = [row for seed in seeds for row in run_episode(env, policy, seed).robots]
    kept = load_checkpoint(target).meta["eval"]["reached"]
    assert sum(row.reached for row in rows) / len(rows) == kept


def test_equal_scores_go_to_the_earliest_point(trained, tmp_path, monkeypatch):
    _, out, _ = trained
    same = {"reached": 0.5, "success": 0.25, "path_ratio_arrived": 1.1}
    monkeypatch.setattr("mrpp_bench.agents.selection.evaluate", lambda *args: dict(same))
    selection = reselect(out, episodes=2, out=tmp_path / "tie.pt")
    frames = [row["frame"] for row in selection.rows]
    assert len(frames) >= 2 and len({row["score"] for row in selection.rows}) == 1
    assert selection.best["frame"] == min(frames)
