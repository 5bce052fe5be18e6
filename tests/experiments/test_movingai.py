"""The MovingAI benchmark runner on small maps and scenarios written here in the format."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from mrpp_bench.baselines.plans import plan_error, sum_of_costs
from mrpp_bench.cli import main
from mrpp_bench.core.maps import GridMap, save_movingai_map
from mrpp_bench.experiments.movingai import (
    BenchmarkError,
    benchmark,
    find_instances,
    ramp,
    read_rows,
    write_scen,
)
from tests.baselines.test_classical import check_plan


def corridor_folder(tmp_path):
    """A 4x8 open map with two scenarios: ``open-1`` solvable at every count, ``walled-1`` on
    a map whose right half is walled off from the left for the 3rd entry (unsolvable from 3
    agents on)."""
    folder = tmp_path / "bench"
    folder.mkdir()
    open_map = np.zeros((4, 8), dtype=bool)
    save_movingai_map(GridMap(open_map), folder / "open.map")
    walled = open_map.copy()
    walled[:, 4] = True
    save_movingai_map(GridMap(walled), folder / "walled.map")
    cells = [(r, c) for r in range(4) for c in range(4)]
    starts = cells[:6]
    goals = cells[10:16]
    write_scen(folder / "open-1.scen", "open.map", 8, 4, starts, goals)
    goals_walled = [goals[0], goals[1], (0, 7), *goals[3:]]  # entry 3 beyond the wall
    write_scen(folder / "walled-1.scen", "walled.map", 8, 4, starts, goals_walled)
    return folder


def test_scen_files_round_trip_and_pair_with_their_maps(tmp_path):
    folder = corridor_folder(tmp_path)
    pairs = find_instances(folder)
    assert [(m.name, s.name) for m, s in pairs] == [
        ("open.map", "open-1.scen"),
        ("walled.map", "walled-1.scen"),
    ]


def test_a_ramp_counts_up_by_step_to_the_entries():
    assert ramp(25, 10, None) == (10, 20)
    assert ramp(25, 5, 12) == (5, 10)
    assert ramp(3, 10, None) == ()


def test_the_benchmark_ramps_until_the_first_failure_and_writes_its_outputs(tmp_path):
    folder = corridor_folder(tmp_path)
    out = tmp_path / "out"
    benchmark(folder, out, solvers=("lacam", "pibt"), step=1, time_limit=5.0)
    rows = read_rows(out)
    walled = [r for r in rows if r["scen"] == "walled-1" and r["solver"] == "lacam"]
    # Solved with 1 and 2 agents; the 3rd agent cannot reach its goal: stopped there.
    assert [(r["agents"], r["solved"]) for r in walled] == [(1, True), (2, True), (3, False)]
    assert "no plan exists" in walled[-1]["reason"]
    opened = [r for r in rows if r["scen"] == "open-1" and r["solver"] == "lacam"]
    assert [r["agents"] for r in opened] == [1, 2, 3, 4, 5, 6] and all(r["solved"] for r in opened)
    for r in opened:
        assert r["sum_of_costs"] >= r["lower_bound"] > 0
        assert r["soc_over_lb"] == pytest.approx(r["sum_of_costs"] / r["lower_bound"])
    with (out / "results.csv").open() as handle:
        assert len(list(csv.DictReader(handle))) == len(rows)
    summary = (out / "summary.md").read_text()
    # The walled map: success 100% up to 2 agents, 0% from 3 on (the failure carries over).
    assert "| walled | lacam | 2 | 1:100% 2:100% 3:0% 4:0% 5:0% 6:0% |" in summary
    readme = (out / "README.md").read_text()
    assert "commit" in readme and "wall time" in readme
    assert (out / "figures" / "success.png").stat().st_size > 0


def test_resume_plays_only_the_missing_tasks_and_refuses_other_settings(tmp_path):
    folder = corridor_folder(tmp_path)
    out = tmp_path / "out"
    benchmark(folder, out, solvers=("lacam",), step=2, time_limit=5.0)
    manifest = json.loads((out / "manifest.json").read_text())
    first = sorted(manifest["tasks"])
    # A task file lost (or corrupted) is played again; the others are kept.
    (out / manifest["tasks"][first[0]]["file"]).write_text("[]")
    seen = []
    benchmark(folder, out, solvers=("lacam",), step=2, time_limit=5.0, resume=True,
              progress=seen.append)  # fmt: skip
    assert len(seen) == 1 and first[0] in seen[0]
    with pytest.raises(BenchmarkError, match="--resume"):
        benchmark(folder, out, solvers=("lacam",), step=2, time_limit=5.0)
    with pytest.raises(BenchmarkError, match="other settings"):
        benchmark(folder, out, solvers=("lacam",), step=3, time_limit=5.0, resume=True)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"solvers": ("lacm",)}, "unknown solver"),
        ({"solvers": ()}, "at least one solver"),
        ({"step": 0}, "step"),
        ({"time_limit": 0}, "time_limit"),
    ],
)
def test_bad_settings_are_named(tmp_path, kwargs, message):
    folder = corridor_folder(tmp_path)
    with pytest.raises(BenchmarkError, match=message):
        benchmark(folder, tmp_path / "out", **kwargs)


def test_a_folder_without_scenarios_or_maps_is_named(tmp_path):
    with pytest.raises(BenchmarkError, match=r"no \.scen"):
        find_instances(tmp_path)
    write_scen(tmp_path / "x.scen", "missing.map", 4, 4, [(0, 0)], [(1, 1)])
    with pytest.raises(BenchmarkError, match=r"missing\.map"):
        find_instances(tmp_path)


def test_the_command_line_runs_it_and_names_mistakes(tmp_path, capsys):
    folder = corridor_folder(tmp_path)
    out = tmp_path / "cli"
    assert (
        main(["movingai", str(folder), "--solvers", "lacam", "--step", "3", "--out", str(out)]) == 0
    )
    assert (out / "summary.md").is_file()
    assert main(["movingai", str(folder), "--solvers", "lacm", "--out", str(tmp_path / "x")]) == 2
    assert "unknown solver" in capsys.readouterr().err


def test_the_plan_check_agrees_with_the_independent_checker_on_broken_plans():
    rng = np.random.default_rng(0)
    obstacles = np.zeros((3, 4), dtype=bool)
    starts, goals = np.array([[0, 0], [2, 3]]), np.array([[0, 3], [2, 0]])
    good = np.array([[[0, 0], [2, 3]], [[0, 1], [2, 2]], [[0, 2], [2, 1]], [[0, 3], [2, 0]]])
    assert plan_error(obstacles, starts, goals, good) is None
    assert sum_of_costs(good, goals) == check_plan(obstacles, starts, goals, good) == 6
    for _ in range(200):
        broken = good.copy()
        t, i = int(rng.integers(0, 4)), int(rng.integers(0, 2))
        broken[t, i] = rng.integers(-1, 4, size=2)
        mine = plan_error(obstacles, starts, goals, broken)
        try:
            check_plan(obstacles, starts, goals, broken)
            theirs = None
        except (AssertionError, IndexError):
            theirs = "invalid"
        assert (mine is None) == (theirs is None), (broken, mine)
