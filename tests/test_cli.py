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
