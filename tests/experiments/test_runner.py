from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import traceback
from pathlib import Path
from types import SimpleNamespace

import pyarrow.parquet as pq
import pytest

import mrpp_bench
from mrpp_bench import rollout
from mrpp_bench.experiments import runner
from mrpp_bench.experiments.runner import (
    PolicyCrash,
    PolicyError,
    load_method,
    read_metadata,
    run_episode,
    run_episodes,
    summarize,
    write_parquet,
)
from tests.experiments.user_policy import PlainPolicy

CHECKPOINTS = Path(__file__).resolve().parents[2] / "checkpoints"

SPEC_COLUMNS = {
    "reached", "steps", "path_length", "optimal_length", "path_ratio", "collisions_wall",
    "collisions_obstacle", "collisions_robot", "cells_visited", "expansions", "replans",
    "decision_ms", "success", "makespan", "sum_of_costs", "search_range",
    "search_range_planner", "search_range_visited",
}  # fmt: skip


def test_table_has_the_spec_columns_and_one_row_per_robot(tmp_path):
    table = run_episodes("mrpp/PaperStatic-v0", "astar", episodes=3, seed=10)
    assert set(table.column_names) >= SPEC_COLUMNS
    assert table.num_rows == 3 * 4
    assert sorted(set(table["seed"].to_pylist())) == [10, 11, 12]
    path = write_parquet(table, tmp_path / "out" / "results.parquet")
    assert pq.read_table(path).equals(table)
    assert [p.name for p in path.parent.iterdir()] == ["results.parquet"]  # no temp file left


def test_summary_uses_episode_values_for_episode_columns():
    table = run_episodes("mrpp/PaperStatic-v0", "random", episodes=3, seed=0)
    robot_mean = sum(table["collisions_robot"].to_pylist()) / table.num_rows
    episode_values = table["episode_collisions_robot"].to_pylist()[::4]
    summaries = summarize(table, ["collisions_robot"], ["collisions_robot"])
    assert summaries[0].n == 12 and summaries[0].mean == pytest.approx(robot_mean)
    assert summaries[1].n == 3 and summaries[1].mean == pytest.approx(sum(episode_values) / 3)


def test_summary_of_arrived_columns_leaves_out_robots_that_never_arrived():
    import pyarrow as pa

    table = pa.table(
        {
            "method": ["m", "m", "m"],
            "seed": [0, 0, 1],
            "reached": [True, False, True],
            "path_length": [10, 100, 20],
            "success": [False, False, True],
        }
    )
    path, success = summarize(table, ["path_length (arrived)"], ["success"])
    assert (path.name, path.n, path.mean) == ("path_length (arrived)", 2, 15.0)
    assert (success.n, success.mean) == (2, 0.5)


def test_mean_path_length_is_over_arrived_robots():
    from mrpp_bench.baselines import make_policy

    # Nobody arrives in three random steps: there is no mean path, not the mean of partial ones.
    env = mrpp_bench.make("mrpp/PaperStatic-v0", max_steps=3)
    result = run_episode(env, make_policy("random"), 0)
    assert not any(robot.reached for robot in result.robots)
    assert math.isnan(result.episode.mean_path_length)
    done = run_episode("mrpp/PaperStatic-v0", make_policy("astar"), 0)
    lengths = [robot.path_length for robot in done.robots if robot.reached]
    assert done.episode.mean_path_length == pytest.approx(sum(lengths) / len(lengths))


@pytest.mark.parametrize("cls", ["WaitingPolicy", "PlainPolicy"])
def test_a_users_policy_class_runs_by_its_import_path(cls):
    table = run_episodes(
        "mrpp/PaperStatic-v0", f"tests.experiments.user_policy:{cls}", episodes=2, seed=0,
        overrides={"max_steps": 4},
    )  # fmt: skip
    assert table.num_rows == 2 * 4
    assert set(table["method"].to_pylist()) == {"waiting" if cls == "WaitingPolicy" else cls}
    assert set(table["path_length"].to_pylist()) == {0}
    assert set(table["expansions"].to_pylist()) == {0}
    assert set(table["search_range_planner"].to_pylist()) == {0}


@pytest.mark.parametrize(
    ("spec", "error", "match"),
    [
        ("astr", ValueError, "did you mean astar"),
        ("no_such_module_here:Policy", ValueError, "no module named 'no_such_module_here'"),
        ("tests.experiments.user_policy:Missing", ValueError, "has no attribute 'Missing'"),
        ("tests.experiments.user_policy:NoAct", PolicyError, "not a policy"),
        ("tests.experiments.user_policy:NOT_A_CLASS", PolicyError, "not a class"),
        ("tests.experiments.user_policy:NeedsArguments", PolicyError, "no arguments"),
        ("tests.experiments.user_policy", ValueError, "unknown method"),
    ],
)
def test_bad_method_specs_say_what_is_wrong(spec, error, match):
    with pytest.raises(error, match=match):
        load_method(spec)


def test_a_policy_whose_act_returns_no_dict_is_named():
    policy = load_method("tests.experiments.user_policy:ListPolicy")
    with pytest.raises(PolicyError, match=r"ListPolicy.act returned a list; it must return a dict"):
        run_episode("mrpp/PaperStatic-v0", policy, 0)
    with pytest.raises(PolicyError, match="no act"):
        run_episode("mrpp/PaperStatic-v0", object(), 0)


def test_decision_time_of_a_call_is_split_among_its_robots(monkeypatch):
    now = [0.0]
    # The playing loop lives in mrpp_bench.rollout (runner re-exports run_episode).
    monkeypatch.setattr(rollout, "time", SimpleNamespace(perf_counter=lambda: now[0]))

    class Timed(PlainPolicy):
        def reset(self, env, observations, infos, seed=None):
            super().reset(env, observations, infos, seed)
            now[0] += 0.100  # plans at reset count towards the first step

        def act(self, observations, infos):
            now[0] += 0.004 * len(self.env.agents) + 0.001 * self.calls
            self.calls += 1
            return super().act(observations, infos)

    policy = Timed()
    policy.calls = 0
    env = mrpp_bench.make("mrpp/PaperStatic-v0", max_steps=5)
    result = run_episode(env, policy, 0)
    acts = [0.004 * 4 + 0.001 * k for k in range(5)]
    assert sum(r.decision_ms for r in result.robots) == pytest.approx(1e3 * (0.1 + sum(acts)))
    # Every robot waits, so all four act on every step and get a quarter of each call.
    for robot in result.robots:
        assert robot.decision_ms == pytest.approx(1e3 * (0.1 + sum(acts)) / 4)
    assert result.episode.decision_ms == pytest.approx(1e3 * (0.1 + sum(acts)))


def test_results_file_records_the_settings(tmp_path):
    table = run_episodes("mrpp/PaperStatic-v0", "astar", 2, 0, {"num_robots": 2})
    path = write_parquet(table, tmp_path / "results.parquet")
    meta = read_metadata(path)
    assert meta["overrides"] == {"num_robots": 2}
    assert meta["env_id"] == "mrpp/PaperStatic-v0" and meta["method"] == "astar"
    config = mrpp_bench.make("mrpp/PaperStatic-v0", num_robots=2).unwrapped.config
    assert meta["config"] == json.loads(config.to_json()) and meta["config"]["num_robots"] == 2
    assert meta["version"] == mrpp_bench.__version__
    assert meta["git_commit"] is None or re.fullmatch(r"[0-9a-f]{40}", meta["git_commit"])
    assert meta["git_dirty"] in (None, True, False)
    assert (meta["git_dirty"] is None) == (meta["git_commit"] is None)
    hashes = set(pq.read_table(path)["config_hash"].to_pylist())
    assert hashes == {meta["config_hash"]} == {config.config_hash()}
    other = run_episodes("mrpp/PaperStatic-v0", "astar", 1, 0)
    assert set(other["config_hash"].to_pylist()).isdisjoint(hashes)


def test_git_commit_is_none_outside_a_checkout(monkeypatch, tmp_path):
    def not_a_repo(*args, **kwargs):
        raise subprocess.CalledProcessError(128, args[0], stderr="fatal: not a git repository")

    monkeypatch.setattr(runner.subprocess, "run", not_a_repo)
    assert runner.git_commit() is None

    def no_git(*args, **kwargs):
        raise FileNotFoundError(2, "No such file or directory: 'git'")

    monkeypatch.setattr(runner.subprocess, "run", no_git)
    assert runner.git_commit() is None


@pytest.mark.parametrize(
    ("episodes", "seed", "match"), [(0, 0, "episodes must be"), (2, -1, "seed must be")]
)
def test_episodes_and_seed_are_checked(episodes, seed, match):
    with pytest.raises(ValueError, match=match):
        run_episodes("mrpp/PaperStatic-v0", "astar", episodes, seed)


def _git(cwd, *args):
    subprocess.run(
        ["git", "-c", "user.name=t", "-c", "user.email=t@example.com", *args],
        cwd=cwd,
        check=True,
        capture_output=True,
    )


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_git_dirty_tells_local_changes_to_tracked_files(tmp_path):
    package = tmp_path / "mrpp_bench"
    package.mkdir()
    (package / "__init__.py").write_text("x = 1\n")
    assert runner.git_dirty(package) is None  # not a git checkout
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", "mrpp_bench/__init__.py")
    _git(tmp_path, "commit", "-q", "-m", "first")
    assert re.fullmatch(r"[0-9a-f]{40}", runner.git_commit(package))
    assert runner.git_dirty(package) is False
    (package / "notes.txt").write_text("untracked files do not count\n")
    assert runner.git_dirty(package) is False
    (package / "__init__.py").write_text("x = 2\n")
    assert runner.git_dirty(package) is True


def test_git_dirty_is_none_without_git(monkeypatch):
    def no_git(*args, **kwargs):
        raise FileNotFoundError(2, "No such file or directory: 'git'")

    monkeypatch.setattr(runner.subprocess, "run", no_git)
    assert runner.git_dirty() is None
    assert (
        runner.results_metadata(
            mrpp_bench.make("mrpp/PaperOpen-v0"), "mrpp/PaperOpen-v0", "astar", None
        )["git_dirty"]
        is None
    )


@pytest.mark.parametrize(
    ("cls", "method", "cause"),
    [("CrashingPolicy", "act", KeyError), ("CrashingResetPolicy", "reset", ValueError)],
)
def test_an_exception_in_a_users_policy_is_a_crash_with_its_traceback(cls, method, cause):
    policy = load_method(f"tests.experiments.user_policy:{cls}")
    with pytest.raises(PolicyCrash, match=rf"{cls}\.{method} raised {cause.__name__}") as crash:
        run_episode("mrpp/PaperStatic-v0", policy, 0)
    assert isinstance(crash.value, RuntimeError)
    assert isinstance(crash.value.__cause__, cause)
    # The user's own frame is in the chained traceback.
    frames = [f.name for f in traceback.extract_tb(crash.value.__cause__.__traceback__)]
    assert method in frames


def test_our_own_policies_errors_are_not_wrapped(monkeypatch):
    from mrpp_bench.baselines import make_policy

    policy = make_policy("astar")

    def refuse(*args, **kwargs):
        raise ValueError("this env does not suit astar")

    monkeypatch.setattr(policy, "reset", refuse)
    with pytest.raises(ValueError, match="does not suit") as error:
        run_episode("mrpp/PaperStatic-v0", policy, 0)
    assert not isinstance(error.value, PolicyCrash)
    # A user's policy raising the same is a crash of the user's code.
    user = load_method("tests.experiments.user_policy:CrashingResetPolicy")
    with pytest.raises(PolicyCrash):
        run_episode("mrpp/PaperStatic-v0", user, 0)


@pytest.mark.parametrize(
    ("cls", "match"),
    [
        ("FloatPolicy", r"FloatPolicy\.act returned action 1\.5 \(float\) for robot_0: an action"),
        (
            "OutOfRangePolicy",
            r"OutOfRangePolicy\.act returned action 99 for robot_0, outside 0\.\.4",
        ),
        ("UnknownAgentPolicy", r"action for 'robot_99', which is not an agent of this env"),
        ("MissingRobotPolicy", r"no action for live robot\(s\) robot_0"),
    ],
)
def test_a_bad_action_from_a_policy_is_a_policy_error_naming_robot_and_action(cls, match):
    policy = load_method(f"tests.experiments.user_policy:{cls}")
    with pytest.raises(PolicyError, match=match) as error:
        run_episode("mrpp/PaperStatic-v0", policy, 0)
    if cls in ("FloatPolicy", "OutOfRangePolicy"):
        # The message names the env's action set.
        assert "relative: 0 forward" in str(error.value)


def test_results_of_a_fixed_map_record_its_own_size(movingai_files):
    map_path, _ = movingai_files
    table = run_episodes("mrpp/MovingAI-v0", "astar", 1, 0, {"map_path": str(map_path)})
    meta = read_metadata(table)
    assert (meta["config"]["height"], meta["config"]["width"]) == (6, 9)


@pytest.mark.parametrize("option", ["", "@eps=0.05", "@shield=pibt", "@eps=0.2,shield=pibt"])
def test_eval_plays_a_dqn_in_lockstep_as_one_episode_at_a_time(dqn_batches, option):
    checkpoint = f"dqn:{CHECKPOINTS / 'paper_static_shared.pt'}"
    table = run_episodes("mrpp/PaperStatic-v0", checkpoint + option, 5, seed=40)
    assert max(dqn_batches) == 5  # all five episodes were in play at once
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    expected = []
    for seed in range(40, 45):
        policy = runner.load_method(checkpoint + option)
        expected.extend(run_episode(env, policy, seed).rows())
    timing = {"decision_ms", "episode_decision_ms"}
    got = table.to_pylist()
    assert [r["seed"] for r in got] == [r["seed"] for r in expected]
    for a, b in zip(got, expected, strict=True):
        for key in b:
            if key not in timing:
                assert a[key] == b[key] or (a[key] != a[key] and b[key] != b[key]), key
    assert len({(r["steps"], r["reached"]) for r in got}) > 1  # the episodes differ


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_a_copy_installed_inside_another_projects_repository_records_no_commit(tmp_path):
    # e.g. a project that keeps its virtual environment inside its own git checkout.
    package = tmp_path / ".venv" / "lib" / "site-packages" / "mrpp_bench"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("x = 1\n")
    (tmp_path / "theirs.py").write_text("y = 1\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", "theirs.py", ".venv/lib/site-packages/mrpp_bench/__init__.py")
    _git(tmp_path, "commit", "-q", "-m", "their project")
    assert runner.git_commit(package) is None
    assert runner.git_dirty(package) is None
