from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
import tomllib

import pyarrow.parquet as pq
import pytest

import mrpp_bench
from mrpp_bench import cli
from mrpp_bench.baselines import make_policy
from mrpp_bench.cli import main
from mrpp_bench.envs.mrpp_env import MultiRobotGridEnv
from mrpp_bench.experiments import runner
from mrpp_bench.experiments.runner import PolicyCrash, read_metadata

STATIC = "mrpp/PaperStatic-v0"


def test_envs_lists_every_id_with_a_description(capsys):
    assert main(["envs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == mrpp_bench.registered_ids()
    assert all(len(line.split()) > 3 for line in lines)


def test_play_prints_the_last_frame_and_metrics(capsys):
    assert main(["play", "mrpp/PaperStatic-v0", "--seed", "2", "--render", "ansi"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^step \d+/256", out, re.M)
    rows = [line for line in out.splitlines() if line.startswith("robot_")]
    assert len(rows) == 4
    # Same seed, same episode: the output repeats exactly.
    main(["play", "mrpp/PaperStatic-v0", "--seed", "2", "--render", "ansi"])
    assert capsys.readouterr().out == out


def test_play_accepts_config_overrides(capsys):
    assert main(["play", "mrpp/Random-16x16-4r-v0", "--set", "num_robots=2"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("robot_")]
    assert len(rows) == 2


def test_eval_prints_a_summary_and_writes_rows(tmp_path, capsys):
    out = tmp_path / "results.parquet"
    args = ["eval", "--env", "mrpp/PaperStatic-v0", "--method", "astar", "--episodes", "3"]
    assert main([*args, "--seed", "0", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert re.search(r"^success\s+3\s+", text, re.M)
    assert re.search(r"^path_length \(arrived\)\s+12\s+", text, re.M)
    assert not re.search(r"^path_length\s+\d", text, re.M)
    import pyarrow.parquet as pq

    assert pq.read_table(out).num_rows == 12


class _ClosedPipe:
    """A stdout whose reader went away: every write raises ``BrokenPipeError``."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        pass

    def fileno(self) -> int:
        return self.fd  # main() points it at devnull: our own descriptor, not the real stdout


def test_eval_writes_the_results_before_printing(tmp_path, monkeypatch):
    # `mrpp-bench eval ... -o ov.parquet | head -1` must keep the results file.
    out = tmp_path / "ov.parquet"
    fd = os.open(os.devnull, os.O_WRONLY)
    try:
        monkeypatch.setattr(sys, "stdout", _ClosedPipe(fd))
        argv = ["eval", "--env", STATIC, "--method", "astar", "--episodes", "1", "-o", str(out)]
        assert main([*argv, "--set", "max_steps=4"]) == 1
    finally:
        monkeypatch.undo()
        os.close(fd)
    assert pq.read_table(out).num_rows == 4


def test_eval_takes_output_as_well_as_out(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    argv = ["eval", "--env", STATIC, "--method", "astar", "--episodes", "1", "--output", str(out)]
    assert main([*argv, "--set", "max_steps=2"]) == 0
    assert pq.read_table(out).num_rows == 4
    capsys.readouterr()


@pytest.fixture
def no_episodes(monkeypatch):
    """Any episode played fails the test: output paths must be checked before."""

    def played(*args, **kwargs):
        raise AssertionError("an episode ran before the output path was checked")

    monkeypatch.setattr(runner, "run_episode", played)


def _output_cases(tmp_path):
    afile = tmp_path / "results.parquet"
    afile.write_text("")
    eval_ = ["eval", "--env", STATIC, "--method", "astar", "--episodes", "1"]
    record = ["record", "--env", STATIC, "--methods", "astar"]
    figure = ["figure", "--env", STATIC, "--methods", "astar"]
    cases = [
        ([*eval_, "-o", f"{afile}/x.parquet"], [f"-o {afile}/x.parquet", f"{afile} exists"]),
        ([*figure, "-o", f"{afile}/sub/f.png"], [f"-o {afile}/sub/f.png", "not a folder"]),
        ([*record, "-o", f"{afile}/x.rrd"], [f"-o {afile}/x.rrd", "not a folder"]),
        (
            [*eval_, "--record-first", "1", "--record-dir", f"{afile}/recs"],
            [f"--record-dir {afile}/recs", "not a folder"],
        ),
        ([*eval_, "-o", str(tmp_path / "out.csv")], ["out.csv", "ending in .parquet"]),
        ([*figure, "-o", str(tmp_path / "fig.jpg")], ["fig.jpg", "ending in .png"]),
        ([*record, "-o", str(tmp_path / "run.png")], ["run.png", "ending in .rrd or .gif"]),
        ([*record, "-o", str(tmp_path)], ["is a folder", "ending in .rrd or .gif"]),
    ]
    if os.path.isdir("/proc/self"):
        # Root passes os.access on /proc; only making a file there tells.
        cases.append(([*eval_, "-o", "/proc/x.parquet"], ["-o /proc/x.parquet", "new files"]))
        cases.append(([*figure, "-o", "/proc/x/f.png"], ["-o /proc/x/f.png", "new files"]))
    return cases


def test_output_paths_are_checked_before_any_episode_runs(tmp_path, capsys, no_episodes):
    for argv, needles in _output_cases(tmp_path):
        err = fails(capsys, argv, *needles)
        assert ".tmp" not in err and "Errno" not in err and len(err.splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.parquet"]  # no probe left


def test_eval_rejects_an_unwritable_path_before_running(tmp_path, capsys):
    args = ["eval", "--env", "mrpp/PaperStatic-v0", "--method", "astar", "--episodes", "500"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_play_with_a_planner(capsys):
    assert main(["play", "mrpp/PaperDynamic-v0", "--seed", "1", "--method", "dstar_lite"]) == 0
    assert "success True" in capsys.readouterr().out


def fails(capsys, argv, *needles):
    """``main(argv)`` exits non-zero with one message on stderr naming ``needles``."""
    try:
        status = main(argv)
    except SystemExit as exit_:  # argparse's own errors
        status = exit_.code
    err = capsys.readouterr().err
    assert status not in (0, None), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


def test_help_lists_every_command_and_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    section = text[text.index("commands:") :]
    for command in ("envs", "play", "eval", "record", "figure"):
        assert re.search(rf"^\s+{command}\s+\w", section, re.M), command
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"mrpp-bench {mrpp_bench.__version__}"


def test_play_takes_env_and_defaults_to_seed_0(capsys):
    assert main(["play", "--env", STATIC]) == 0
    default = capsys.readouterr().out
    assert main(["play", "--env", STATIC, "--seed", "0"]) == 0
    assert capsys.readouterr().out == default
    assert main(["play", STATIC, "--seed", "0"]) == 0  # the positional id still works
    assert capsys.readouterr().out == default
    assert main(["play", "--env", STATIC, "--seed", "1"]) == 0
    assert capsys.readouterr().out != default
    fails(capsys, ["play"], "no env id", "--env")
    fails(capsys, ["play", STATIC, "--env", "mrpp/PaperOpen-v0"], "two env ids")


@pytest.mark.parametrize(
    "argv",
    [
        ["play", "--env", "mrpp/PaperStatc-v0"],
        ["play", "mrpp/PaperStatc-v0"],
        ["eval", "--env", "mrpp/PaperStatc-v0", "--method", "astar"],
        ["record", "--env", "mrpp/PaperStatc-v0", "-o", "x.rrd"],
        ["figure", "--env", "mrpp/PaperStatc-v0", "-o", "x.png"],
    ],
)
def test_a_misspelt_env_id_gets_the_closest_ids_in_every_command(capsys, argv):
    err = fails(capsys, argv, "unknown env id 'mrpp/PaperStatc-v0'", STATIC)
    assert len(err.splitlines()) == 1 and "atari" not in err


@pytest.mark.parametrize(
    "argv",
    [
        ["play", "--env", STATIC, "--method", "astr"],
        ["eval", "--env", STATIC, "--method", "astr"],
        ["record", "--env", STATIC, "--methods", "random,astr", "-o", "x.rrd"],
        ["figure", "--env", STATIC, "--methods", "astr", "-o", "x.png"],
    ],
)
def test_a_misspelt_method_gets_the_closest_names(capsys, argv):
    fails(capsys, argv, "unknown method 'astr'", "did you mean astar")


def test_eval_out_is_the_results_file_and_records_the_settings(tmp_path, capsys):
    out = tmp_path / "results.parquet"
    argv = ["eval", "--env", STATIC, "--method", "astar", "--episodes", "2", "-o", str(out)]
    assert main([*argv, "--set", "num_robots=6", "--set", "num_moving=(1,2)"]) == 0
    capsys.readouterr()
    table = pq.read_table(out)
    assert table.num_rows == 2 * 6
    meta = read_metadata(out)
    assert meta["overrides"] == {"num_robots": 6, "num_moving": [1, 2]}
    assert meta["config"]["num_robots"] == 6 and meta["config"]["num_moving"] == [1, 2]
    assert set(table["config_hash"].to_pylist()) == {meta["config_hash"]}


def test_set_reads_python_literals_and_falls_back_to_strings(tmp_path, capsys, movingai_files):
    assert cli._parse_override("num_moving=(1,4)") == ("num_moving", (1, 4))
    assert cli._parse_override("view=local") == ("view", "local")
    assert cli._parse_override("density=0.1") == ("density", 0.1)
    assert cli._parse_override("map_path=maps/foo.map") == ("map_path", "maps/foo.map")
    argv = ["play", "--env", "mrpp/PaperDynamic-v0", "--set", "num_moving=(1,4)"]
    assert main(argv) == 0
    map_path, _ = movingai_files
    assert main(["play", "--env", "mrpp/MovingAI-v0", "--set", f"map_path={map_path}"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["eval", "--env", STATIC, "--method", "astar", "--episodes", "0"], ["--episodes", ">= 1"]),
        (["eval", "--env", STATIC, "--method", "astar", "--seed", "-1"], ["--seed", ">= 0"]),
        (["play", "--env", STATIC, "--seed", "-1"], ["--seed", ">= 0"]),
        (["eval", "--env", STATIC, "--method", "astar", "--record-first", "1"], ["--record-dir"]),
        (["eval", "--env", STATIC, "--method", "astar", "--record-dir", "d"], ["--record-first"]),
        (["play", "--env", STATIC, "--set", "view_radius=3"], ["view_radius=3", "view='local'"]),
        (["play", "--env", STATIC, "--set", "map_path=a.map"], ["map_path", "map_kind='blocks'"]),
        (["play", "--env", STATIC, "--set", "map_text=..."], ["map_text", "map_kind='ascii'"]),
        (["play", "--env", STATIC, "--set", "num_robots=100000"], ["num_robots", "1023"]),
        (["play", "--env", STATIC, "--set", "no_such_field=1"], ["unknown config field"]),
        (["play", "--env", STATIC, "--method", "no_such_module_x:P"], ["no module named"]),
        (
            ["eval", "--env", STATIC, "--method", "tests.experiments.user_policy:Missing"],
            ["has no attribute 'Missing'"],
        ),
        (
            ["play", "--env", STATIC, "--method", "tests.experiments.user_policy:NoAct"],
            ["not a policy"],
        ),
        (
            ["play", "--env", STATIC, "--method", "tests.experiments.user_policy:ListPolicy"],
            ["act returned a list"],
        ),
    ],
)
def test_cli_mistakes_get_a_message_and_a_nonzero_exit(capsys, argv, needles):
    fails(capsys, argv, *needles)


def test_a_binary_map_file_is_named(tmp_path, capsys):
    path = tmp_path / "room.map"
    path.write_bytes(b"\x1f\x8b\x08\x00\xff binary")
    fails(capsys, ["play", "--env", "mrpp/MovingAI-v0", "--set", f"map_path={path}"], "room.map")


@pytest.mark.parametrize("cls", ["WaitingPolicy", "PlainPolicy"])
def test_eval_and_play_take_a_users_policy_class(tmp_path, capsys, cls):
    spec = f"tests.experiments.user_policy:{cls}"
    out = tmp_path / "mine.parquet"
    argv = ["eval", "--env", STATIC, "--method", spec, "--episodes", "2", "--set", "max_steps=3"]
    assert main([*argv, "-o", str(out)]) == 0
    assert "path_length (arrived)" in capsys.readouterr().out
    assert read_metadata(out)["method"] == spec
    assert main(["play", "--env", STATIC, "--method", spec, "--set", "max_steps=3"]) == 0
    assert f"method {spec}" in capsys.readouterr().out


def test_figure_takes_out_and_a_users_policy(tmp_path, capsys):
    out = tmp_path / "fig.png"
    methods = "astar,tests.experiments.user_policy:WaitingPolicy"
    argv = ["figure", "--env", "mrpp/PaperOpen-v0", "--methods", methods, "--set", "max_steps=8"]
    assert main([*argv, "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()


def test_a_closed_pipe_ends_quietly():
    # The reader goes away before anything is written, as `mrpp-bench envs | head -1` can.
    for argv in (["envs"], ["play", "--env", STATIC]):
        proc = subprocess.Popen(
            [sys.executable, "-m", "mrpp_bench.cli", *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        proc.stdout.close()
        err = proc.stderr.read().decode()
        proc.wait(timeout=120)
        proc.stderr.close()
        # Nothing but, on a fresh checkout, the first-run notice.
        assert [line for line in err.splitlines() if line != cli.COLD_CACHE_NOTICE] == [], err
        assert proc.returncode == 1


def test_a_cold_numba_cache_is_announced_once(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert cli.cold_cache()
    monkeypatch.setattr(cli, "_notice_shown", False)
    assert main(["play", "--env", STATIC, "--set", "max_steps=2"]) == 0
    assert capsys.readouterr().err.strip() == cli.COLD_CACHE_NOTICE
    assert main(["play", "--env", STATIC, "--set", "max_steps=2"]) == 0
    assert capsys.readouterr().err == ""

    # numba's own layout under NUMBA_CACHE_DIR: the folder name and the SHA-1 of its path.
    def index(folder: str, module: str) -> None:
        path = str(cli.Path(cli.__file__).parent / folder)
        cache = tmp_path / f"{folder}_{hashlib.sha1(path.encode()).hexdigest()}"
        cache.mkdir(exist_ok=True)
        (cache / f"{module}.f-1.py311.nbi").write_bytes(b"")

    # One module cached is not enough: every kernel module needs its index.
    index("core", "search")
    assert cli.cold_cache()
    for module in ("observation", "rewards", "world"):
        index("core", module)
    # The env's kernels are cached: a method without kernels of its own compiles nothing more...
    assert not cli.cold_cache([make_policy("random")])
    # ... while A*'s and D* Lite's compile on their first use.
    assert cli.cold_cache([make_policy("astar")])
    index("baselines", "policies")  # the single-robot planners' recovery kernel
    assert not cli.cold_cache([make_policy("astar")])
    assert cli.cold_cache([make_policy("dstar_lite")])
    assert cli.cold_cache(["astar", "dstar_lite"])  # a sweep's method names
    assert not cli.cold_cache(["astar", "dqn:x.pt"])
    index("baselines", "dstar_lite")
    assert not cli.cold_cache([make_policy("dstar_lite")])
    assert cli.cold_cache(["prioritized"]) and cli.cold_cache(["windowed@window=4"])
    index("baselines", "prioritized")
    assert not cli.cold_cache(["prioritized", "windowed"])
    # PIBT's kernel serves pibt and lacam (with or without options); lacam has its own too.
    assert cli.cold_cache(["lacam@max_iterations=10"]) and cli.cold_cache([make_policy("pibt")])
    index("baselines", "pibt")
    assert not cli.cold_cache(["pibt", "dstar_lite"])
    assert cli.cold_cache(["lacam@max_iterations=10"])
    index("baselines", "lacam")
    assert cli.cold_cache(["lacam@max_iterations=10"])  # the classical LaCAM's kernels too
    index("baselines", "classical")
    assert not cli.cold_cache(["lacam@max_iterations=10", "lacam_star", "pibt"])
    # A DQN behind the collision shield runs the shield's kernel (and PIBT's).
    assert cli.cold_cache(["dqn:x.pt@shield=pibt"]) and not cli.cold_cache(["dqn:x.pt@eps=0.1"])
    index("baselines", "shield")
    assert not cli.cold_cache(["dqn:x.pt@eps=0.1,shield=pibt"])
    assert cli.cold_cache(["cost_to_go"])  # the teacher's kernel
    index("baselines", "teacher")
    assert not cli.cold_cache(["cost_to_go", "astar"])
    assert {p.stem for p in cli._kernel_modules()} == {
        "teacher",
        "search",
        "observation",
        "rewards",
        "world",
        "dstar_lite",
        "pibt",
        "policies",
        "prioritized",
        "lacam",
        "shield",
        "classical",
    }


def test_a_policy_module_in_the_current_folder_is_found(tmp_path, monkeypatch, capsys):
    (tmp_path / "my_cwd_policy.py").write_text(
        "from mrpp_bench.baselines.base import Policy\n\n\n"
        "class MyPolicy(Policy):\n"
        '    name = "mine"\n\n'
        "    def act(self, observations, infos):\n"
        "        return {agent: 4 for agent in self.env.agents}\n"
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.delitem(sys.modules, "my_cwd_policy", raising=False)
    argv = ["eval", "--env", STATIC, "--method", "my_cwd_policy:MyPolicy", "--episodes", "1"]
    assert main([*argv, "--set", "max_steps=2", "-o", "mine.parquet"]) == 0
    assert set(pq.read_table(tmp_path / "mine.parquet")["method"].to_pylist()) == {"mine"}
    capsys.readouterr()
    sys.modules.pop("my_cwd_policy", None)


USER = "tests.experiments.user_policy"


def test_a_bug_in_a_users_policy_shows_its_traceback(capsys):
    # Not one line that hides where it happened: the CLI lets PolicyCrash through.
    for cls, cause in (("CrashingPolicy", KeyError), ("CrashingResetPolicy", ValueError)):
        with pytest.raises(PolicyCrash, match=cls) as crash:
            main(["play", "--env", STATIC, "--method", f"{USER}:{cls}"])
        assert isinstance(crash.value.__cause__, cause)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("cls", "needles"),
    [
        ("FloatPolicy", ["FloatPolicy.act returned action 1.5", "robot_0", "integer in 0..4"]),
        ("OutOfRangePolicy", ["OutOfRangePolicy.act returned action 99", "robot_0", "0..4"]),
        ("UnknownAgentPolicy", ["UnknownAgentPolicy.act", "'robot_99', which is not an agent"]),
        ("MissingRobotPolicy", ["MissingRobotPolicy.act", "no action for live robot(s) robot_0"]),
    ],
)
def test_a_bad_action_from_a_users_policy_is_one_line(capsys, cls, needles):
    err = fails(capsys, ["play", "--env", STATIC, "--method", f"{USER}:{cls}"], *needles)
    assert len(err.splitlines()) == 1


def test_a_key_error_prints_its_message_without_quotes(monkeypatch, capsys):
    env = MultiRobotGridEnv()

    def envs(_):
        env.action_space("robot_9")  # the env's own KeyError for an unknown agent
        return 0

    monkeypatch.setattr(cli, "_cmd_envs", envs)
    err = fails(capsys, ["envs"], "unknown agent 'robot_9'")
    assert err.startswith("mrpp-bench: error: unknown agent") and err.rstrip().endswith("robot_3")


def test_the_version_is_the_same_everywhere():
    pyproject = cli.Path(mrpp_bench.__file__).parent.parent / "pyproject.toml"
    version = tomllib.loads(pyproject.read_text())["project"]["version"]
    assert mrpp_bench.__version__ == version
    minor = ".".join(version.split(".")[:2])
    # The env's version history says what this release changed for users.
    history = MultiRobotGridEnv.__doc__.split("Version history:")[1]
    assert f"mrpp-bench {minor}" in history


def test_eval_prints_rates_with_wilson_intervals_and_clusters_robot_rows(capsys):
    from mrpp_bench.experiments.stats import wilson

    args = ["eval", "--env", "mrpp/Random-16x16-4r-v0", "--method", "random", "--episodes", "20"]
    assert main(args) == 0
    clustered = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    low, high = wilson(0, 20)
    # No random episode succeeds: a Wilson interval, not "0.000 ± 0.000".
    assert clustered["success"].split()[2:] == ["0.000", f"[{low:.3f},", f"{high:.3f}]"]
    assert main([*args, "--cluster", "none"]) == 0
    independent = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert independent["success"] == clustered["success"]  # one value per episode anyway

    def width(line: str) -> float:
        low, high = line.split("[")[1].rstrip("]").split(",")
        return float(high) - float(low)

    # Robots of an episode share its map: clustered, their interval is not the narrower one.
    assert width(clustered["reached"]) >= width(independent["reached"])
    assert "clustered by episode" in clustered["metric"]
    assert "independent" in independent["metric"]
    # eval draws a map per seed: clustering by map is clustering by episode there.
    assert main([*args, "--cluster", "map"]) == 0
    by_map = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert by_map["reached"] == clustered["reached"]


def test_record_takes_a_repeated_method_option(tmp_path, capsys):
    out = tmp_path / "two.rrd"
    args = ["record", "--env", "mrpp/Random-16x16-4r-v0", "--method", "pibt"]
    assert main([*args, "--method", "astar", "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines[:2]] == ["pibt", "astar"]


def test_play_and_eval_of_a_lifelong_id_report_throughput_not_first_goal_metrics(capsys):
    env = ["--env", "mrpp/LifelongRooms-33x33-16r-v0", "--set", "max_steps=40"]
    assert main(["play", *env, "--method", "pibt"]) == 0
    played = capsys.readouterr().out
    assert "throughput" in played and "makespan" not in played
    assert main(["eval", *env, "--method", "pibt", "--episodes", "2"]) == 0
    rows = {line.split()[0] for line in capsys.readouterr().out.splitlines()[2:]}
    assert {"throughput", "goals_per_robot", "service_time", "service_lb"} <= rows
    assert not rows & {"success", "makespan", "sum_of_costs", "path_ratio"}


def test_play_renders_every_nth_frame_and_the_last(capsys):
    args = ["play", "--env", "mrpp/Random-16x16-4r-v0", "--render", "ansi", "--seed", "3"]
    assert main([*args, "--set", "max_steps=25", "--every", "10"]) == 0
    headers = [line for line in capsys.readouterr().out.splitlines() if line.startswith("step ")]
    steps = [int(line.split()[1].split("/")[0]) for line in headers]
    assert steps[:-1] == [10, 20] and steps[-1] > 20  # then the last frame, once
    assert main([*args, "--set", "max_steps=5", "--every-step"]) == 0
    headers = [line for line in capsys.readouterr().out.splitlines() if line.startswith("step ")]
    assert [int(h.split()[1].split("/")[0]) for h in headers] == [1, 2, 3, 4, 5]
    assert main(["play", "--env", "mrpp/Random-16x16-4r-v0", "--every", "2"]) == 2
    assert "add --render ansi" in capsys.readouterr().err


def test_methods_with_several_options_stay_whole():
    """``--method`` values are split at commas, but a ``key=value`` part is one more option of
    the method before it."""
    methods = "dqn:x.pt@eps=0.05,shield=pibt,astar,lacam@max_iterations=1000,time_limit=5"
    assert cli._parse_methods(methods) == [
        "dqn:x.pt@eps=0.05,shield=pibt",
        "astar",
        "lacam@max_iterations=1000,time_limit=5",
    ]
    with pytest.raises(ValueError, match="follows no METHOD@option"):
        cli._parse_methods("eps=0.1,astar")


def test_eval_without_a_terminal_prints_progress_lines_as_episodes_end(capsys, monkeypatch):
    monkeypatch.setattr(cli._EpisodeLines.__init__, "__defaults__", (0.0,))
    assert main(["eval", "--env", "mrpp/Random-16x16-4r-v0", "--method", "astar",
                 "--episodes", "3"]) == 0  # fmt: skip
    lines = [x for x in capsys.readouterr().err.splitlines() if "episodes," in x]
    assert [x.split(": ")[1].split(" ")[0] for x in lines] == ["1/3", "2/3", "3/3"]


def test_record_without_a_terminal_prints_a_progress_line_as_each_method_ends(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.setattr(cli._EpisodeLines.__init__, "__defaults__", (0.0,))
    args = ["record", "--env", "mrpp/Random-16x16-4r-v0", "--methods", "pibt,astar,random"]
    assert main([*args, "-o", str(tmp_path / "three.rrd")]) == 0
    lines = [x for x in capsys.readouterr().err.splitlines() if "episodes," in x]
    assert [x.split(": ")[1].split(" ")[0] for x in lines] == ["1/3", "2/3", "3/3"]
    assert lines[0].startswith("3 methods on mrpp/Random-16x16-4r-v0 seed 0: ")
    assert "ep/s" in lines[-1] and "about 0 s left" in lines[-1]


def _first_clash(split, seeds: range):
    """Plain reference: the first part (training, then validation) any seed of ``seeds``
    falls in, with the seeds of the range in it; None when every seed is held out."""
    for name, part in (("training", split.training), ("validation", split.validation)):
        hit = [s for s in seeds if s in part]
        if hit:
            return name, range(hit[0], hit[-1] + 1)
    return None


def test_eval_checks_every_seed_of_its_range_against_the_training_split():
    import argparse
    import types

    from mrpp_bench.agents.checkpoint import SeedSplit

    split = SeedSplit(range(0, 10), range(10, 20))
    policy = types.SimpleNamespace(seed_split=split)
    for seed in range(26):
        for episodes in range(1, 7):
            args = argparse.Namespace(
                seed=seed, episodes=episodes, allow_training_seeds=False, method="m"
            )
            clash = _first_clash(split, range(seed, seed + episodes))
            if clash is None:
                assert cli._evaluation_seed(args, policy) == seed
                continue
            part, seeds = clash
            with pytest.raises(ValueError, match=f"seeds {seeds.start}..{seeds.stop - 1} are "):
                cli._evaluation_seed(args, policy)
            with pytest.raises(ValueError, match=f"m's {part} seeds"):
                cli._evaluation_seed(args, policy)
            args.allow_training_seeds = True
            assert cli._evaluation_seed(args, policy) == seed
    args = argparse.Namespace(seed=None, episodes=50, allow_training_seeds=False, method="m")
    assert cli._evaluation_seed(args, policy) == split.held_out == 20
