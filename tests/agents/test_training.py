"""Training end to end on a tiny config: it learns, checkpoints load, resume is exact."""

from __future__ import annotations

import dataclasses
import platform
import sys
from pathlib import Path

import pytest
import torch

from mrpp_bench.agents.checkpoint import CheckpointError, load_checkpoint
from mrpp_bench.agents.config import TrainConfigError, load_train_config
from mrpp_bench.agents.dqn import (
    BEST_FILE,
    CHECKPOINT_FILE,
    MASK,
    SNAPSHOT_DIR,
    _network_with,
    evaluate,
    reuse_freed_memory,
    selection_score,
    train,
)
from mrpp_bench.agents.policy import DQNPolicy, build_qnet
from mrpp_bench.baselines import make_policy
from mrpp_bench.envs.registration import make
from mrpp_bench.experiments.runner import run_episode
from tests.agents.conftest import TINY

pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested")


def reached_share(env, policy, seeds):
    rows = [row for seed in seeds for row in run_episode(env, policy, seed).robots]
    return sum(row.reached for row in rows) / len(rows)


def test_a_short_seeded_run_beats_random_by_a_wide_margin(trained):
    config, out, result = trained
    env = make(config.env_id, **config.env)
    seeds = range(2_000_000, 2_000_040)
    learned = reached_share(env, DQNPolicy.load(out / CHECKPOINT_FILE), seeds)
    random = reached_share(env, make_policy("random"), seeds)
    assert learned >= random + 0.3, (learned, random)
    assert result.evaluations and result.frames == config.train.total_frames


def test_every_evaluation_leaves_a_snapshot_of_its_network(trained):
    config, out, result = trained
    snapshots = sorted((out / SNAPSHOT_DIR).glob("frames_*.pt"))
    rows = result.evaluations
    assert [int(path.stem.split("_")[1]) for path in snapshots] == [row["frame"] for row in rows]
    assert len(rows) >= 2
    loaded = [load_checkpoint(path) for path in snapshots]
    # Each snapshot holds the network its evaluation scored: evaluating it again gives the row.
    for checkpoint, row in zip(loaded, rows, strict=True):
        qnet = build_qnet(checkpoint.config, checkpoint.signature)
        qnet.load_state_dict(checkpoint.state_dict)
        again = evaluate(config, qnet, checkpoint.signature)
        assert again["reached"] == row["reached"] and again["success"] == row["success"]
    first, last = loaded[0].state_dict, loaded[-1].state_dict
    assert any(not torch.equal(first[key], last[key]) for key in first)
    # best.pt is the snapshot with the best selection score.
    best = max(range(len(rows)), key=lambda k: selection_score(rows[k]))
    best_state = load_checkpoint(out / BEST_FILE).state_dict
    assert all(torch.equal(best_state[key], loaded[best].state_dict[key]) for key in best_state)


def test_averaged_evaluation_scores_the_mean_of_the_last_snapshots(tmp_path):
    config = load_train_config(TINY).replace_train(
        total_frames=1920, eval_every=640, eval_episodes=4, average_last=2
    )
    result = train(config, tmp_path / "averaged")
    snapshots = [
        load_checkpoint(p) for p in sorted((tmp_path / "averaged" / SNAPSHOT_DIR).glob("*.pt"))
    ]
    assert len(snapshots) == 3
    latest = load_checkpoint(tmp_path / "averaged" / CHECKPOINT_FILE)
    for key, value in latest.state_dict.items():
        parts = [snapshot.state_dict[key] for snapshot in snapshots[-2:]]
        if value.is_floating_point():
            assert torch.allclose(value, (parts[0] + parts[1]) / 2), key
            assert not torch.equal(value, parts[1]) or torch.equal(parts[0], parts[1]), key
    # The logged score is the averaged network's, as dqn:checkpoint.pt plays it.
    qnet = build_qnet(latest.config, latest.signature)
    qnet.load_state_dict(latest.state_dict)
    again = evaluate(config, qnet, latest.signature)
    row = result.evaluations[-1]
    assert (again["reached"], again["success"]) == (row["reached"], row["success"])
    assert latest.meta["averaged_evaluations"] == 2
    # Building the evaluated network leaves torch's global generator alone (training draws
    # exploration and replay samples from it).
    before = torch.get_rng_state()
    _network_with(config, latest.signature, latest.state_dict)
    assert torch.equal(before, torch.get_rng_state())
    # Averaging changes what is evaluated, not what is learned: the online snapshots equal a
    # run without it, bit for bit.
    plain = tmp_path / "plain"
    train(config.replace_train(average_last=1), plain)
    for mine, theirs in zip(snapshots, sorted((plain / SNAPSHOT_DIR).glob("*.pt")), strict=True):
        other = load_checkpoint(theirs).state_dict
        assert all(torch.equal(mine.state_dict[k], other[k]) for k in other)


@pytest.mark.skipif(
    sys.platform != "linux" or platform.libc_ver()[0] != "glibc", reason="glibc's mallopt only"
)
def test_freed_memory_is_kept_for_reuse_on_glibc():
    assert reuse_freed_memory() is True


def test_checkpoint_for_another_env_names_both(trained):
    _, out, _ = trained
    policy = DQNPolicy.load(out / CHECKPOINT_FILE)
    other = make("mrpp/Random-16x16-4r-v0")  # 4 robots, not 1
    observations, infos = other.reset(seed=0)
    with pytest.raises(CheckpointError, match=r"trained on .*1 robots.*the env is .*4 robots"):
        policy.reset(other, observations, infos, 0)


def test_truncated_and_foreign_checkpoints_fail_clearly(trained, tmp_path):
    _, out, _ = trained
    whole = (out / CHECKPOINT_FILE).read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(cut)
    # A text file: the message must not pass on torch's advice to load with weights_only=False.
    text = tmp_path / "README.md"
    text.write_text("# not a checkpoint\n")
    with pytest.raises(CheckpointError, match="cannot be read") as error:
        load_checkpoint(text)
    assert "weights_only" not in str(error.value)
    # A run's folder: the message names the .pt files in it.
    with pytest.raises(CheckpointError, match=r"is a folder \(it holds best.pt, checkpoint.pt"):
        load_checkpoint(out)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="format"):
        load_checkpoint(foreign)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")


def test_resume_after_an_interruption_gives_the_same_weights(trained, tmp_path):
    config, out, _ = trained
    # Stop after the first segment (as a crash after its checkpoint would), then resume.
    half = config.replace_train(total_frames=config.train.eval_every)
    first = tmp_path / "resumed"
    train(half, first)
    # Resuming with the full length continues where the checkpoint left off.
    train(config, first, resume=True)
    a = load_checkpoint(out / CHECKPOINT_FILE).state_dict
    b = load_checkpoint(first / CHECKPOINT_FILE).state_dict
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert (first / "episodes.csv").read_text() == (out / "episodes.csv").read_text()


def test_learning_rate_decays_to_its_end_and_resumes_exactly_with_soft_targets_and_averaging(
    tmp_path,
):
    config = load_train_config(TINY).replace_train(
        total_frames=1280,
        eval_every=640,
        eval_episodes=4,
        lr_decay_frames=960,
        lr_end=2e-4,
        target_tau=0.05,
        average_last=2,
    )
    whole, part = tmp_path / "whole", tmp_path / "part"
    train(config, whole)
    train(config.replace_train(total_frames=640), part)
    state = torch.load(part / "resume.pt", weights_only=True)
    # Learning from frame 256: 13 of the decay's 30 batches (of 32 frames) done by frame 640.
    assert state["optimiser"]["param_groups"][0]["lr"] == pytest.approx(1e-3 - 13 / 30 * 8e-4)
    train(config, part, resume=True)
    state = torch.load(part / "resume.pt", weights_only=True)
    assert state["optimiser"]["param_groups"][0]["lr"] == pytest.approx(2e-4)
    a = load_checkpoint(whole / CHECKPOINT_FILE).state_dict
    b = load_checkpoint(part / CHECKPOINT_FILE).state_dict
    for key in a:
        assert torch.equal(a[key], b[key]), key
    # The soft-updated target network resumes exactly too (and moved off the online one).
    whole_loss = torch.load(whole / "resume.pt", weights_only=True)["loss"]
    targets = [k for k in whole_loss if k.startswith("target_")]
    assert targets
    for key in targets:
        assert torch.equal(whole_loss[key], state["loss"][key]), key
    online = [k for k in whole_loss if k.startswith("value_network_params")]
    assert any(not torch.equal(whole_loss[k], whole_loss["target_" + k]) for k in online), (
        "soft targets should lag the online network"
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('env_id = "mrpp/PaperStatic-v0"\n[train]\nlearning_rate = 0.1\n', "learning_rate"),
        ('[train]\nrecipe = "fast"\n', "recipe='fast'"),
        ("[train]\nbatch_size = 0\n", "batch_size must be >= 1"),
        ("[train]\nlr_end = 1e-4\n", r"lr_end=0\.0001 needs lr_decay_frames"),
        (
            "[train]\nlr = 1e-3\nlr_decay_frames = 100\nlr_end = 0.01\n",
            r"lr_end must be in \(0, lr=0.001\]",
        ),
        ("[train]\naverage_last = 0\n", "average_last must be >= 1"),
        ("[train]\ntarget_tau = 1.5\n", r"target_tau must be in \[0, 1\)"),
        # The open bound: tau = 1 would copy the online network every update (no target).
        ("[train]\ntarget_tau = 1.0\n", r"target_tau must be in \[0, 1\)"),
        ("[train]\ngamma = 0.0\n", r"gamma must be in \(0, 1\]"),
        # TOML booleans are not integers (Python's bool is one: `seed = true` would be 1).
        ("[train]\nseed = true\n", "seed must be an integer, got True"),
        ("[train]\nnum_worlds = false\n", "num_worlds must be an integer, got False"),
        ("[train]\nlr = true\n", "lr must be a number, got True"),
        ("[train]\nskip_padding = 1\n", "skip_padding must be true or false, got 1"),
        ("[train]\noptimizer_eps = 0.0\n", "optimizer_eps must be > 0"),
        ("[network]\nchannels = [8, -1]\n", "channels"),
        (
            "[network]\nshare_params = false\n[train]\nskip_padding = true\n",
            "skip_padding = true needs .network. share_params = true",
        ),
    ],
)
def test_bad_training_configs_name_the_field(tmp_path, text, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(TrainConfigError, match=message):
        load_train_config(bad)


def test_learning_curve_figures(trained, tmp_path):
    from mrpp_bench.recording.figures import draw_curve_comparison, draw_learning_curves

    _, out, _ = trained
    one = draw_learning_curves(tmp_path / "curves.png", out, "tiny")
    both = draw_curve_comparison(tmp_path / "cmp.png", {"a": [out], "b": [out, out]}, "tiny")
    for path in (one, both):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_train_command_answers_mistakes(tmp_path, capsys):
    from mrpp_bench.cli import main

    assert main(["train", str(tmp_path / "missing.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('env_id = "mrpp/PaperStatc-v0"\n')
    assert main(["train", str(bad), "--out", str(tmp_path / "run")]) == 2
    assert "mrpp/PaperStatic-v0" in capsys.readouterr().err  # the closest id
    assert main(["train", str(TINY), "--out", str(tmp_path / "run"), "--resume"]) == 2
    assert "resume.pt does not exist" in capsys.readouterr().err


def test_the_defaults_are_a_valid_config():
    from mrpp_bench.agents.config import build_config

    config = build_config({}, "defaults")
    assert config.train.eval_every % config.train.frames_per_batch == 0


def test_a_truncated_resume_file_fails_clearly(trained, tmp_path):
    config, out, _ = trained
    (tmp_path / "resume.pt").write_bytes((out / "resume.pt").read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="cannot be read"):
        train(config, tmp_path, resume=True)
    # The whole file is plain data: it loads without unpickling code.
    assert torch.load(out / "resume.pt", weights_only=True)["frames"] == config.train.total_frames


def test_a_resume_file_with_the_old_replay_layout_is_refused(trained, tmp_path):
    config, out, _ = trained
    state = torch.load(out / "resume.pt", weights_only=True)
    del state["replay_format"]  # as written before observations were bit-packed
    torch.save(state, tmp_path / "resume.pt")
    with pytest.raises(CheckpointError, match=r"layout .bytes.*reads .packbits-1"):
        train(config, tmp_path, resume=True)


def test_a_fresh_start_into_a_finished_run_is_refused(trained):
    config, out, _ = trained
    before = (out / "eval.csv").read_text()
    with pytest.raises(CheckpointError, match="already holds a training run"):
        train(config, out)
    assert (out / "eval.csv").read_text() == before


@pytest.mark.parametrize("optimizer", ["adam", "rmsprop"])
def test_the_optimiser_takes_its_eps_from_the_config(optimizer):
    from mrpp_bench.agents.checkpoint import EnvSignature
    from mrpp_bench.agents.dqn import make_learner, make_training_env

    config = load_train_config(TINY).replace_train(optimizer=optimizer, optimizer_eps=1.5e-4)
    env = make_training_env(config)
    signature = EnvSignature.of(make(config.env_id, **config.env), config.env_id)
    optimiser = make_learner(config, env, signature).optimiser
    assert [group["eps"] for group in optimiser.param_groups] == [1.5e-4]
    env.close()


def test_skip_padding_trains_on_live_rows_only(tmp_path, monkeypatch):
    """With skip_padding every batch the loss sees is live robot rows, one robot a frame."""
    from torchrl.objectives import DQNLoss

    config = load_train_config(TINY)
    config = dataclasses.replace(
        config,
        env={**config.env, "num_robots": 2},
        train=dataclasses.replace(
            config.train, skip_padding=True, total_frames=640, eval_every=320, eval_episodes=2
        ),
    )
    seen = []
    forward = DQNLoss.forward

    def spy(self, tensordict):
        seen.append((tuple(tensordict.batch_size), tuple(tensordict[MASK].shape)))
        assert tensordict[MASK].all()
        return forward(self, tensordict)

    monkeypatch.setattr(DQNLoss, "forward", spy)
    result = train(config, tmp_path)
    assert result.updates == len(seen) > 0
    assert all(mask == (rows, 1) for (rows,), mask in seen)
    # Fewer rows than the 32 frames x 2 robots of a full batch: finished robots were dropped.
    assert min(rows for (rows,), _ in seen) < 64


def test_resuming_with_another_config_names_the_fields_that_differ(trained, tmp_path):
    config, out, _ = trained
    (tmp_path / "resume.pt").write_bytes((out / "resume.pt").read_bytes())
    other = config.replace_train(lr=config.train.lr * 2, skip_padding=True, total_frames=9_600)
    # total_frames may change on resume: it is not named.
    with pytest.raises(CheckpointError, match=r"differs in train\.lr, train\.skip_padding\)"):
        train(other, tmp_path, resume=True)


def test_a_checkpoint_with_a_field_from_a_newer_version_says_so(trained, tmp_path):
    import json

    _, out, _ = trained
    payload = torch.load(out / CHECKPOINT_FILE, weights_only=True)
    config = json.loads(payload["config"])
    config["train"]["a_later_field"] = 1
    payload["config"] = json.dumps(config)
    torch.save(payload, tmp_path / "newer.pt")
    with pytest.raises(CheckpointError, match=r"written by a newer mrpp-bench than .*; upgrade"):
        load_checkpoint(tmp_path / "newer.pt")


class _Planted:
    """An object whose unpickling runs code: what weights-only loading must never do."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_loading_is_weights_only_a_pickled_object_is_refused_unrun(trained, tmp_path):
    _, out, _ = trained
    payload = torch.load(out / CHECKPOINT_FILE, map_location="cpu", weights_only=True)
    marker = tmp_path / "ran.txt"
    payload["state_dict"] = {**payload["state_dict"], "extra": _Planted(str(marker))}
    planted = tmp_path / "planted.pt"
    torch.save(payload, planted)
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(planted)
    assert not marker.exists()


def test_a_checkpoint_for_the_other_action_set_is_refused_by_name(trained):
    from mrpp_bench.agents.checkpoint import EnvSignature

    _, out, _ = trained
    trained_for = load_checkpoint(out / CHECKPOINT_FILE).signature
    other = dataclasses.replace(
        trained_for, action_set="relative" if trained_for.action_set == "absolute" else "absolute"
    )
    assert isinstance(other, EnvSignature)
    with pytest.raises(CheckpointError, match=r": action_set differ"):
        trained_for.check_matches(other, "x.pt")
    trained_for.check_matches(trained_for, "x.pt")  # the same env passes


def test_a_failed_checkpoint_write_leaves_the_previous_one_whole(trained, tmp_path, monkeypatch):
    from mrpp_bench.agents import checkpoint as checkpoint_module

    _, out, _ = trained
    loaded = load_checkpoint(out / CHECKPOINT_FILE)
    target = tmp_path / "checkpoint.pt"
    checkpoint_module.save_checkpoint(target, loaded.config, loaded.signature, loaded.state_dict)
    before = target.read_bytes()

    def half_then_fail(obj, path):
        with open(path, "wb") as f:
            f.write(b"PK\x03\x04 half a checkpoint")
        raise OSError("disk full")

    monkeypatch.setattr(checkpoint_module.torch, "save", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        checkpoint_module.save_checkpoint(
            target, loaded.config, loaded.signature, loaded.state_dict
        )
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.pt"]


def test_every_training_world_of_a_segment_stays_below_the_evaluation_seeds():
    from mrpp_bench.agents.dqn import world_seed_base

    config = load_train_config(TINY)  # 8 worlds
    # Seed 1, segment 0: worlds 8000..8007. With eval_seed 8004 the first world is below it,
    # the last four are not: refused, not only when world 0 reaches it.
    clash = config.replace_train(seed=1, eval_seed=8004)
    with pytest.raises(ValueError, match="reach the evaluation seeds 8004"):
        world_seed_base(clash, 0)
    fits = config.replace_train(seed=1, eval_seed=8008)
    assert world_seed_base(fits, 0) == 8000
    with pytest.raises(ValueError, match="segment 1 reach"):
        world_seed_base(fits, 1)


def test_train_seed_option_overrides_the_config_and_names_the_default_folder(
    tmp_path, monkeypatch, capsys
):
    from mrpp_bench import cli

    seen = {}

    def fake_train(config, out, resume=False, on_progress=None):
        seen["seed"], seen["out"] = config.train.seed, Path(out)
        raise ValueError("stop here")  # the command turns it into one line, exit 2

    monkeypatch.setattr("mrpp_bench.agents.dqn.train", fake_train)
    monkeypatch.chdir(tmp_path)
    config = tmp_path / "mine.toml"  # its own seed is 3: --seed 0 must still win
    config.write_text(TINY.read_text().replace("seed = 0", "seed = 3"))
    assert cli.main(["train", str(config), "--seed", "0"]) == 2
    assert seen == {"seed": 0, "out": Path("runs/mine-seed0")}
    assert cli.main(["train", str(config)]) == 2
    assert seen == {"seed": 3, "out": Path("runs/mine-seed3")}
    assert "stop here" in capsys.readouterr().err


def test_the_best_checkpoint_and_its_score_survive_resume(trained, tmp_path):
    import shutil

    from mrpp_bench.agents.dqn import BEST_FILE, RESUME_FILE

    config, out, _ = trained
    run = tmp_path / "run"
    shutil.copytree(out, run)
    # As if an earlier evaluation had scored higher than any the resumed run will reach.
    state = torch.load(run / RESUME_FILE, map_location="cpu", weights_only=False)
    state["best_score"] = 10.0
    torch.save(state, run / RESUME_FILE)
    best = (run / BEST_FILE).read_bytes()
    longer = config.replace_train(total_frames=config.train.total_frames + config.train.eval_every)
    train(longer, run, resume=True)
    assert (run / BEST_FILE).read_bytes() == best  # a worse evaluation did not replace it
    assert torch.load(run / RESUME_FILE, map_location="cpu", weights_only=False)[
        "best_score"
    ] == pytest.approx(10.0)


def test_epsilon_anneals_linearly_over_eps_frames_of_world_steps(tmp_path):
    # The schedule counts frames (world steps), not batches: a loop that stepped it once a
    # batch would anneal 32x slower here and still learn a little.
    config = load_train_config(TINY).replace_train(total_frames=1600, eps_frames=800)
    seen = []
    train(config, tmp_path / "run", on_progress=lambda s: seen.append((s["frames"], s["epsilon"])))
    start, end = config.train.eps_start, config.train.eps_end
    assert len(seen) >= 10
    for frames, epsilon in seen:
        want = max(end, start - (start - end) * frames / config.train.eps_frames)
        assert epsilon == pytest.approx(want, abs=1e-5), frames  # float32 steps
    assert seen[-1][1] == pytest.approx(end)
