"""A trained DQN as a method: the policy API, eval, play and record (Q values logged)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pyarrow.parquet as pq
import pytest
from rerun.chunk import RrdReader

from mrpp_bench.agents.checkpoint import VALIDATION_SEEDS
from mrpp_bench.agents.dqn import CHECKPOINT_FILE
from mrpp_bench.agents.policy import DQNPolicy, parse_dqn_method
from mrpp_bench.cli import main
from mrpp_bench.envs.registration import make
from mrpp_bench.experiments.runner import run_episode

pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested")


def overrides(config) -> list[str]:
    return [arg for k, v in config.env.items() for arg in ("--set", f"{k}={v!r}")]


def test_greedy_is_deterministic_and_epsilon_is_seeded(trained):
    config, out, _ = trained
    env = make(config.env_id, **config.env)
    path = out / CHECKPOINT_FILE

    def actions(policy, seed):
        result = run_episode(env, policy, seed)
        return [cell for robot in result.trace.robots.values() for cell in robot.cells]

    assert actions(DQNPolicy.load(path), 5) == actions(DQNPolicy.load(path), 5)
    noisy = parse_dqn_method(f"dqn:{path}@eps=0.5")
    assert noisy.epsilon == 0.5 and noisy.name.endswith("@eps=0.5")
    assert actions(noisy, 5) == actions(parse_dqn_method(f"dqn:{path}@eps=0.5"), 5)
    with pytest.raises(ValueError, match="options are eps=E and shield=pibt"):
        parse_dqn_method(f"dqn:{path}@epsilon=0.1")


def test_method_options_name_the_method_and_bad_ones_are_refused(trained):
    _, out, _ = trained
    path = out / CHECKPOINT_FILE
    both = parse_dqn_method(f"dqn:{path}@eps=0.05, shield = pibt")
    assert (both.epsilon, both.shield) == (0.05, "pibt")
    assert both.name == f"dqn:{CHECKPOINT_FILE}@eps=0.05,shield=pibt"
    assert parse_dqn_method(f"dqn:{path}@shield=none").name == f"dqn:{CHECKPOINT_FILE}"
    with pytest.raises(ValueError, match="needs a checkpoint path"):
        parse_dqn_method("dqn:@shield=pibt")
    for spec, match in (
        ("@shield=pbit", "shield must be one of none, pibt (none: no shield), got 'pbit'"),
        ("@shields=pibt", "options are eps=E and shield=pibt"),
        ("@eps=0.1,eps=0.2", "eps is given twice"),
        ("@eps=x", "eps must be a number"),
        ("@eps=2", "eps must be within [0, 1], got 2"),
        ("@eps=0.1@shield=pibt", "separate options with commas, not @"),
        ("@sheild=pibt", "(did you mean shield?)"),
        ("@shield=pbit", "got 'pbit' (did you mean pibt?)"),
        ("@shield", "shield needs a value, e.g. shield=pibt"),
        ("@", "nothing after @"),
    ):
        with pytest.raises(ValueError, match=re.escape(match)):
            parse_dqn_method(f"dqn:{path}{spec}")


def _robot_collisions(env, policy, seeds) -> int:
    return sum(run_episode(env, policy, seed).episode.collisions_robot for seed in seeds)


def test_the_shield_removes_robot_collisions_and_keeps_an_explorers_draw(trained):
    config, out, _ = trained
    path = out / CHECKPOINT_FILE
    crowded = make(config.env_id, **{**config.env, "num_robots": 10})
    seeds = range(6)
    assert _robot_collisions(crowded, parse_dqn_method(f"dqn:{path}"), seeds) > 0
    assert _robot_collisions(crowded, parse_dqn_method(f"dqn:{path}@shield=pibt"), seeds) == 0
    # One robot on an open map meets nobody: an exploring robot's draw ranks first, so the
    # shielded episode is the unshielded one.
    alone = make(config.env_id, **config.env)

    def cells(method):
        result = run_episode(alone, parse_dqn_method(method), 3)
        return [c for robot in result.trace.robots.values() for c in robot.cells]

    assert cells(f"dqn:{path}@eps=1") == cells(f"dqn:{path}@eps=1,shield=pibt")


@pytest.mark.parametrize("option", ["shield=pibt", "eps=0.2,shield=pibt"])
def test_shielded_episodes_in_stacked_worlds_match_those_through_pettingzoo(trained, option):
    from mrpp_bench import rollout

    config, out, _ = trained
    path = out / CHECKPOINT_FILE
    make_env = lambda: make(config.env_id, **{**config.env, "num_robots": 10})  # noqa: E731
    episodes = [(seed, None, 100 + seed) for seed in range(5)]

    def rows(method, stacked):
        played = rollout.play_lockstep(
            make_env, parse_dqn_method(method), episodes, "x", slots=3, stacked=stacked
        )
        timing = {"decision_ms", "episode_decision_ms"}
        return [
            {k: v for k, v in row.items() if k not in timing} for r in played for row in r.rows()
        ]

    shielded = rows(f"dqn:{path}@{option}", True)
    assert shielded == rows(f"dqn:{path}@{option}", False)
    assert shielded != rows(f"dqn:{path}@{option.replace('shield=pibt', 'shield=none')}", True)


def test_all_live_robots_in_one_forward_pass(trained, monkeypatch):
    config, out, _ = trained
    env = make(config.env_id, **{**config.env, "num_robots": 1})
    policy = DQNPolicy.load(out / CHECKPOINT_FILE)
    calls = []
    (net,) = policy._frozen_nets  # a loaded policy runs inference copies of its network
    forward = net.forward
    monkeypatch.setattr(net, "forward", lambda x: calls.append(x.shape) or forward(x))
    result = run_episode(env, policy, 1)
    assert len(calls) == result.episode.length  # one call per step, not per robot


def test_eval_and_record_with_a_checkpoint(trained, tmp_path, capsys):
    config, out, _ = trained
    method = f"dqn:{out / CHECKPOINT_FILE}"
    results = tmp_path / "dqn.parquet"
    argv = ["eval", "--env", config.env_id, "--method", method, "--episodes", "5"]
    assert main([*argv, *overrides(config), "-o", str(results)]) == 0
    table = pq.read_table(results)
    assert set(table["method"].to_pylist()) == {"dqn:checkpoint.pt"}
    # By default on held-out seeds: from the end of the validation seeds on.
    held_out = config.train.eval_seed + VALIDATION_SEEDS
    assert sorted(set(table["seed"].to_pylist())) == list(range(held_out, held_out + 5))
    rrd = tmp_path / "dqn.rrd"
    argv = ["record", "--env", config.env_id, "--methods", f"astar,{method}", "-o", str(rrd)]
    assert main([*argv, *overrides(config)]) == 0
    capsys.readouterr()
    q_chunks = [
        chunk for chunk in RrdReader(rrd).stream().to_chunks() if "/q/" in str(chunk.entity_path)
    ]
    paths = {str(chunk.entity_path).replace("\\", "") for chunk in q_chunks}
    assert paths == {f"/dqn:checkpoint.pt/q/robot_0/action_{k}" for k in range(5)}
    assert not any(str(c.entity_path).startswith("/astar/q") for c in q_chunks)
    values = np.concatenate(
        [c.to_record_batch().column(c.to_record_batch().num_columns - 1) for c in q_chunks]
    )
    assert len(values) > 0


def test_a_missing_checkpoint_is_one_line(capsys):
    assert main(["eval", "--env", "mrpp/PaperStatic-v0", "--method", "dqn:nope.pt"]) == 2
    assert "checkpoint nope.pt does not exist" in capsys.readouterr().err


def test_a_checkpoint_plays_a_lifelong_variant_of_its_env(trained):
    config, out, _ = trained
    env = make(config.env_id, **{**config.env, "on_goal": "next", "goal_mode": "random"})
    policy = DQNPolicy.load(out / CHECKPOINT_FILE)
    result = run_episode(env, policy, 3)
    episode = result.episode
    # Every robot acts until the time limit (a lifelong robot never leaves), and the
    # lifelong columns are filled.
    assert episode.length == env.config.max_steps
    assert all(len(r.cells) == env.config.max_steps + 1 for r in result.trace.robots.values())
    assert episode.throughput is not None and episode.goals_per_robot >= 0


def test_eval_refuses_the_seeds_a_checkpoint_learned_or_was_selected_on(trained, capsys):
    config, out, _ = trained
    method = f"dqn:{out / CHECKPOINT_FILE}"
    argv = ["eval", "--env", config.env_id, "--method", method, "--episodes", "3"]
    eval_seed = config.train.eval_seed
    for seed, part in ((0, "training"), (eval_seed - 1, "training"), (eval_seed + 7, "validation")):
        assert main([*argv, *overrides(config), "--seed", str(seed)]) == 2
        err = capsys.readouterr().err
        assert f"{part} seeds" in err and f"--seed {eval_seed + VALIDATION_SEEDS}" in err
    assert main([*argv, *overrides(config), "--seed", "0", "--allow-training-seeds"]) == 0
    assert "seeds 0..2" in capsys.readouterr().out
    # Planners have no training seeds: their default stays 0.
    plain = ["eval", "--env", config.env_id, "--method", "astar", "--episodes", "1"]
    assert main([*plain, *overrides(config)]) == 0
    assert "seeds 0..0" in capsys.readouterr().out


@pytest.mark.parametrize("epsilon", [0.1, 0.3])
def test_epsilon_explores_about_that_share_of_the_steps(trained, epsilon):
    # Over many decisions on one observation, a uniform random action replaces the greedy one
    # with probability epsilon, and lands on another action 4 times in 5: E * 4/5 differ.
    config, out, _ = trained
    env = make(config.env_id, **config.env)
    observations, infos = env.reset(seed=1)
    greedy = DQNPolicy.load(out / CHECKPOINT_FILE)
    greedy.reset(env, observations, infos, 0)
    best = greedy.act(observations, infos)
    noisy = parse_dqn_method(f"dqn:{out / CHECKPOINT_FILE}@eps={epsilon}")
    noisy.reset(env, observations, infos, 0)
    draws = 4000
    differ = sum(noisy.act(observations, infos) != best for _ in range(draws))
    expected = epsilon * 4 / 5
    assert abs(differ / draws - expected) < 4 * np.sqrt(expected * (1 - expected) / draws)


def test_a_per_robot_checkpoint_plays_each_robot_with_its_own_weights(trained, tmp_path):
    import dataclasses

    import torch

    from mrpp_bench.agents.checkpoint import EnvSignature, save_checkpoint
    from mrpp_bench.agents.policy import build_qnet

    config, _, _ = trained
    per_robot = dataclasses.replace(
        config,
        env={**config.env, "num_robots": 2},
        network=dataclasses.replace(config.network, share_params=False),
    )
    env = make(per_robot.env_id, **per_robot.env)
    signature = EnvSignature.of(env, per_robot.env_id)
    state = build_qnet(per_robot, signature).state_dict()
    weights = [k for k, v in state.items() if v.ndim == 3 and v.shape[1] == 5]
    biases = [k for k, v in state.items() if v.ndim == 2 and v.shape == (2, 5)]
    (last_weight,), (last_bias,) = weights[-1:], biases[-1:]
    # Output layers that ignore the observation: robot 0 always prefers action 1, robot 1
    # action 3 (a loader that gave every robot robot 0's weights would make both pick 1).
    state[last_weight] = torch.zeros_like(state[last_weight])
    state[last_bias] = torch.zeros_like(state[last_bias])
    state[last_bias][0, 1] = 1.0
    state[last_bias][1, 3] = 1.0
    path = save_checkpoint(tmp_path / "two.pt", per_robot, signature, state)
    policy = DQNPolicy.load(path)
    observations, infos = env.reset(seed=0)
    policy.reset(env, observations, infos, 0)
    assert policy.act(observations, infos) == {"robot_0": 1, "robot_1": 3}
    result = run_episode(env, policy, 0)
    assert result.episode.length > 0


def test_a_checkpoint_without_env_plays_its_own_env_and_overrides(trained, capsys, tmp_path):
    config, out, _ = trained
    method = f"dqn:{out / 'best.pt'}"
    assert main(["play", "--method", method, "--seed", "2000000"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f"{config.env_id}  seed 2000000")
    assert "--set num_robots=1" in captured.err and "(the checkpoint's)" in captured.err
    # One robot, as trained: the robot table has robot_0 only.
    assert "robot_0" in captured.out and "robot_1" not in captured.out
    # The user's --set wins over the checkpoint's: a seed whose episode runs past 5 steps,
    # cut at 5.
    seed = next(
        s
        for s in range(2_000_000, 2_000_050)
        if main(["play", "--method", method, "--seed", str(s)]) == 0
        and int(re.search(r"  steps (\d+)", capsys.readouterr().out).group(1)) > 5
    )
    assert main(["play", "--method", method, "--seed", str(seed), "--set", "max_steps=5"]) == 0
    assert int(re.search(r"  steps (\d+)", capsys.readouterr().out).group(1)) == 5
    gif = tmp_path / "e.gif"
    assert main(["record", "--methods", f"{method},astar", "-o", str(gif)]) == 0
    assert gif.is_file()


def test_a_mismatch_names_the_set_flags_that_fix_it(trained, capsys):
    config, out, _ = trained
    method = f"dqn:{out / 'best.pt'}"
    code = main(
        [
            *("eval", "--env", config.env_id, "--method", method, "--episodes", "1"),
            *("--set", "height=8", "--set", "width=8", "--set", "density=0.0"),
            *("--set", "max_steps=20", "--set", "reward=sparse"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "--set num_robots=1" in err and "--set view_radius=3" in err
    assert "--set reward=paper_astar" in err  # a string as --set reads it back
    assert "--set height" not in err  # only the fields that differ
    assert main(["eval", "--env", "mrpp/PaperStatic-v0", "--method", method]) == 2
    assert f"--env {config.env_id}" in capsys.readouterr().err


def test_checkpoints_of_different_envs_need_an_env(trained, tmp_path, capsys):
    config, out, _ = trained
    import shutil

    from mrpp_bench.agents.checkpoint import load_checkpoint, save_checkpoint

    other = tmp_path / "other.pt"
    checkpoint = load_checkpoint(out / "best.pt")
    changed = dataclasses.replace(config, env={**config.env, "max_steps": 30})
    save_checkpoint(other, changed, checkpoint.signature, checkpoint.state_dict)
    shutil.copy(out / "best.pt", tmp_path / "same.pt")
    methods = f"dqn:{tmp_path / 'same.pt'},dqn:{other}"
    assert main(["record", "--methods", methods, "-o", str(tmp_path / "x.rrd")]) == 2
    assert "different envs" in capsys.readouterr().err


def test_uint8_observations_give_the_same_actions(trained):
    config, out, _ = trained
    policy = DQNPolicy.load(out / "best.pt")
    for dtype in ("float32", "uint8"):
        env = make(config.env_id, **config.env, observation_dtype=dtype)
        result = run_episode(env, policy, 2_000_003)
        if dtype == "float32":
            expected = [r.cells for r in result.trace.robots.values()]
    assert [r.cells for r in result.trace.robots.values()] == expected


def test_a_shared_network_plays_any_robot_count_and_a_per_robot_one_does_not(trained):
    from mrpp_bench.agents.checkpoint import CheckpointError, load_checkpoint
    from mrpp_bench.agents.policy import build_qnet

    config, out, _ = trained
    assert config.network.share_params and config.env["num_robots"] == 1
    env = make(config.env_id, **{**config.env, "num_robots": 3})
    result = run_episode(env, DQNPolicy.load(out / CHECKPOINT_FILE), 2_000_000)
    assert len(result.robots) == 3 and result.episode.length > 0
    signature = load_checkpoint(out / CHECKPOINT_FILE).signature
    per_robot = dataclasses.replace(config.network, share_params=False)
    policy = DQNPolicy(build_qnet(per_robot, signature), signature)
    assert not policy.any_robot_count
    with pytest.raises(CheckpointError, match="num_robots differ"):
        run_episode(env, policy, 2_000_000)


def test_a_checkpoint_with_guidance_on_another_id_is_told_to_add_just_the_guidance(capsys):
    """The general-family checkpoint (local view, shared network, guidance channels) on a
    bigger map: the observation option alone makes it fit, and the message says so first."""
    method = "dqn:checkpoints/random_32x32_16r_demo.pt"
    args = ["eval", "--env", "mrpp/Random-64x64-16r-v0", "--method", method, "--episodes", "1"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "add --set guidance=cost_to_go to play it on this env's episodes" in err
    assert "--env mrpp/Random-32x32-16r-v0" in err  # its own env stays the other way out
    assert main([*args, "--set", "guidance=cost_to_go"]) == 0
    # On the study's global image the guidance is not enough: no such hint.
    assert main([*args[:2], "mrpp/PaperStatic-v0", *args[3:]]) == 2
    assert "to play it on this env's episodes" not in capsys.readouterr().err


def test_the_shielded_dynamic_checkpoint_plays_alike_in_stacked_worlds_and_pettingzoo():
    """Relative actions, bouncing obstacles, the shared goal: the shipped dynamic checkpoint
    behind the shield gives the same rows both ways, and other rows than without it."""
    from pathlib import Path

    from mrpp_bench import rollout

    checkpoint = Path(__file__).resolve().parents[2] / "checkpoints" / "paper_dynamic_demo.pt"
    make_env = lambda: make("mrpp/PaperDynamic-v0", guidance="cost_to_go")  # noqa: E731
    episodes = [(seed, None, seed) for seed in range(6)]
    timing = {"decision_ms", "episode_decision_ms"}

    def rows(method, stacked):
        played = rollout.play_lockstep(
            make_env, parse_dqn_method(method), episodes, "x", slots=4, stacked=stacked
        )
        return [
            {k: v for k, v in row.items() if k not in timing} for r in played for row in r.rows()
        ]

    shielded = rows(f"dqn:{checkpoint}@shield=pibt", True)
    assert shielded == rows(f"dqn:{checkpoint}@shield=pibt", False)
    assert shielded != rows(f"dqn:{checkpoint}", True)
    assert sum(row["collisions_robot"] for row in shielded) == 0
