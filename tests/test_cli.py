from __future__ import annotations

import re

import mrpp_bench
from mrpp_bench.cli import main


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
    assert re.search(r"^path_length\s+12\s+", text, re.M)
    import pyarrow.parquet as pq

    assert pq.read_table(out).num_rows == 12


def test_eval_rejects_an_unwritable_path_before_running(tmp_path, capsys):
    args = ["eval", "--env", "mrpp/PaperStatic-v0", "--method", "astar", "--episodes", "500"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_play_with_a_planner(capsys):
    assert main(["play", "mrpp/PaperDynamic-v0", "--seed", "1", "--method", "dstar_lite"]) == 0
    assert "success True" in capsys.readouterr().out
