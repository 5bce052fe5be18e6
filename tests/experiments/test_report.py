"""The report: the study's tables from paired (map seed, run) episodes, with 95% intervals."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from fractions import Fraction
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.cli import main
from mrpp_bench.core.metrics import EpisodeMetrics, situation_class, situation_classes
from mrpp_bench.experiments import report as report_module
from mrpp_bench.experiments import sweep as sweep_module
from mrpp_bench.experiments.report import (
    bypass_tables,
    episode_table,
    method_table,
    paired_episodes,
    situation_tables,
    write_report,
)
from mrpp_bench.experiments.spec import load_experiment
from mrpp_bench.experiments.sweep import MANIFEST, read_results, sweep

ROOT = Path(__file__).resolve().parents[2]
NAN = math.nan
PNG = b"\x89PNG\r\n\x1a\n"

# -- a hand-made results set ----------------------------------------------------------------------

ENV, HASH = "mrpp/E-v0", "h1"
# (map_seed, run): planner (search range, mean path, bypasses, static cells), learned (range,
# mean path), the situation class by hand.
EPISODES = {
    (0, 0): ((50, 10.0, 0, 0), (30, 12.0), 3),  # no obstacles
    (1, 0): ((100, 20.0, 1, 20), (40, 20.0), 4),  # the same mean path (range smaller too)
    (1, 1): ((100, 20.0, 2, 20), (80, 22.0), 1),  # 80 < 90% of 100
    (2, 0): ((100, 18.0, 3, 15), (95, 25.0), 2),  # 95 >= 90
    (2, 1): ((60, 18.0, 1, 15), (70, 19.0), 2),  # learned range larger
    (3, 0): ((70, NAN, 0, 10), (40, NAN), 1),  # nobody home on either side: never equal paths
    (3, 1): ((90, 16.0, 2, 10), (81, 17.0), 2),  # exactly 90%: not below
}
SITUATIONS = [EPISODES[k][2] for k in sorted(EPISODES)]


def _robot_rows(
    env,
    config_hash,
    method,
    map_seed,
    run,
    search_range,
    mean_path,
    bypasses,
    cells,
    reached=(True, True),
    path_ratio=(1.0, 1.5),
):
    """Two robot rows of one episode, the episode columns repeated on both."""
    episode = {
        "env_id": env,
        "config_hash": config_hash,
        "method": method,
        "map_seed": map_seed,
        "run": run,
        "seed": run,
        "search_range": search_range,
        "mean_path_length": None if math.isnan(mean_path) else mean_path,
        "episode_bypasses": bypasses,
        "success": all(reached),
        "map_static_cells": cells,
        "makespan": 30,
        "episode_collisions_wall": 1,
        "episode_collisions_obstacle": 0,
        "episode_collisions_robot": 2,
    }
    return [
        episode
        | {
            "agent": f"robot_{i}",
            "reached": reached[i],
            "path_ratio": path_ratio[i] if reached[i] else NAN,
            "steps": 10 + i,
            "decision_ms": 2.0,
        }
        for i in range(2)
    ]


def hand_made_rows() -> pa.Table:
    rows = []
    for (map_seed, run), (planner, learned, _) in EPISODES.items():
        rows += _robot_rows(ENV, HASH, "astar", map_seed, run, *planner)
        cells = planner[3]
        rows += _robot_rows(
            ENV, HASH, "dqn", map_seed, run, learned[0], learned[1], 0, cells, reached=(True, False)
        )
    # Unpaired: only the planner played (4, 0), only the learned method (5, 0).
    rows += _robot_rows(ENV, HASH, "astar", 4, 0, 10, 5.0, 1, 3)
    rows += _robot_rows(ENV, HASH, "dqn", 5, 0, 10, 5.0, 0, 3)
    # Pairs of another env, another config of this env, and a third method: not in the tables.
    for env, config_hash in (("mrpp/Other-v0", HASH), (ENV, "h2")):
        rows += _robot_rows(env, config_hash, "astar", 1, 1, 500, 50.0, 5, 0)
        rows += _robot_rows(env, config_hash, "dqn", 1, 1, 5, 50.0, 0, 0)
    rows += _robot_rows(ENV, HASH, "other", 1, 0, 1, 1.0, 9, 20)
    return pa.Table.from_pylist(rows)


def test_episode_table_has_one_entry_per_method_and_episode():
    episodes = episode_table(hand_made_rows())
    keys = list(
        zip(
            episodes["method"],
            episodes["env_id"],
            episodes["config_hash"],
            episodes["map_seed"],
            episodes["run"],
            strict=True,
        )
    )
    assert len(keys) == len(set(keys)) == 2 * 7 + 2 + 4 + 1
    assert set(episodes) >= {"search_range", "mean_path_length", "episode_bypasses"}


def test_paired_episodes_align_both_methods_and_classify_each_pair():
    pairs = paired_episodes(episode_table(hand_made_rows()), ENV, HASH, "astar", "dqn")
    # The 7 pairs in (map seed, run) order; the unpaired and foreign episodes are left out.
    assert pairs["situation"].tolist() == SITUATIONS
    assert pairs["planner_search_range"].tolist() == [EPISODES[k][0][0] for k in sorted(EPISODES)]
    assert pairs["learned_search_range"].tolist() == [EPISODES[k][1][0] for k in sorted(EPISODES)]
    assert pairs["has_obstacles"].tolist() == [EPISODES[k][0][3] > 0 for k in sorted(EPISODES)]
    assert pairs["planner_episode_bypasses"].tolist() == [0, 1, 2, 3, 1, 0, 2]
    assert pairs["learned_success"].tolist() == [0.0] * 7
    assert pairs["planner_success"].tolist() == [1.0] * 7
    assert np.isnan(pairs["learned_mean_path_length"][5])
    # No pair at all: empty tables, not an error.
    none = paired_episodes(episode_table(hand_made_rows()), ENV, HASH, "astar", "missing")
    assert len(none["situation"]) == 0


def test_situation_tables_count_and_average_each_class():
    pairs = paired_episodes(episode_table(hand_made_rows()), ENV, HASH, "astar", "dqn")
    tables = situation_tables(pairs)
    assert list(tables) == [1, 2, 3, 4]
    expected = {
        # count, planner ranges, learned ranges, planner paths, learned paths (NaN left out)
        1: (2, [100, 70], [80, 40], [20.0], [22.0]),
        2: (3, [100, 60, 90], [95, 70, 81], [18.0, 18.0, 16.0], [25.0, 19.0, 17.0]),
        3: (1, [50], [30], [10.0], [12.0]),
        4: (1, [100], [40], [20.0], [20.0]),
    }
    for s, (count, p_range, l_range, p_path, l_path) in expected.items():
        t = tables[s]
        assert t["count"] == count
        assert t["share"] == pytest.approx(count / 7)
        for key, values in (
            ("planner_range", p_range),
            ("learned_range", l_range),
            ("planner_path", p_path),
            ("learned_path", l_path),
        ):
            e = t[key]
            assert e.n == len(values), (s, key)
            assert e.mean == pytest.approx(np.mean(values)), (s, key)
            if len(values) > 1:
                sd = np.std(values, ddof=1)
                assert e.half == pytest.approx(1.96 * sd / math.sqrt(len(values)))
            else:
                assert math.isnan(e.half)
    assert sum(t["count"] for t in tables.values()) == 7


def test_bypass_tables_split_by_the_planners_bypasses():
    pairs = paired_episodes(episode_table(hand_made_rows()), ENV, HASH, "astar", "dqn")
    tables = bypass_tables(pairs)
    once, more = tables["table4"][1], tables["table4"][2]
    # Bypasses per pair: 0, 1, 2, 3, 1, 0, 2.
    assert once["count"] == 2
    assert once["planner_range"].mean == pytest.approx(80.0)  # 100, 60
    assert once["learned_range"].mean == pytest.approx(55.0)  # 40, 70
    assert more["count"] == 3
    assert more["planner_range"].mean == pytest.approx((100 + 100 + 90) / 3)
    assert more["learned_range"].mean == pytest.approx((80 + 95 + 81) / 3)
    assert more["learned_range"].n == 3
    t5 = tables["table5"]
    assert (t5["planner"]["min"], t5["planner"]["max"]) == (50.0, 100.0)
    assert (t5["learned"]["min"], t5["learned"]["max"]) == (30.0, 95.0)
    assert t5["planner"]["mean"].mean == pytest.approx((50 + 100 + 100 + 100 + 60 + 70 + 90) / 7)
    assert t5["learned"]["mean"].n == 7
    none = bypass_tables(paired_episodes(episode_table(hand_made_rows()), ENV, HASH, "astar", "x"))
    assert none["table4"][1]["count"] == 0 and math.isnan(none["table5"]["planner"]["min"])


def test_method_table_of_the_hand_made_rows():
    rows = hand_made_rows()
    table = method_table(rows, episode_table(rows), ENV, HASH, ["dqn", "astar", "absent"])
    assert list(table) == ["dqn", "astar"]
    assert table["astar"]["episodes"] == 8 and table["dqn"]["episodes"] == 8
    assert table["astar"]["success"].mean == 1.0
    assert table["dqn"]["success"].mean == pytest.approx(1 / 8)  # only (5, 0) all home
    # dqn: robot_1 never home (the hand-made rows of (5, 0) have both home).
    assert table["dqn"]["reached"].mean == pytest.approx((7 * 1 + 2) / 16)
    assert table["dqn"]["path_ratio"].mean == pytest.approx((7 * 1.0 + 1.0 + 1.5) / 9)
    assert table["astar"]["path_ratio"].mean == pytest.approx(1.25)
    assert table["astar"]["collisions_robot"].mean == 2.0
    assert table["astar"]["decision_ms_per_step"] == pytest.approx(2.0 / 10.5)


def _percentile(values: list[int], q: float) -> float:
    """The q-th percentile by hand: linear between the closest ranks of the sorted values."""
    ordered = sorted(values)
    position = q / 100 * (len(ordered) - 1)
    low = int(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


def test_collisions_are_reported_with_their_median_p95_and_max_beside_the_mean():
    # Heavy-tailed by hand: most episodes none, one with 37 robot collisions.
    robot = [0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 0, 37, 0, 1, 0, 0, 0, 0, 4, 0]
    obstacle = [0, 1, 0, 0, 3, 0, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    rows = []
    for map_seed, (r, o) in enumerate(zip(robot, obstacle, strict=True)):
        for row in _robot_rows(ENV, HASH, "astar", map_seed, 0, 10, 5.0, 0, 3):
            rows.append(row | {"episode_collisions_robot": r, "episode_collisions_obstacle": o})
    rows = pa.Table.from_pylist(rows)
    table = method_table(rows, episode_table(rows), ENV, HASH)
    t = table["astar"]
    for kind, values in (("robot", robot), ("obstacle", obstacle), ("wall", [1] * 20)):
        tail = t[f"collisions_{kind}_tail"]
        ordered = sorted(values)
        median = (ordered[9] + ordered[10]) / 2  # 20 values: the middle two
        assert tail.median == pytest.approx(median)
        assert tail.p95 == pytest.approx(_percentile(values, 95))
        assert tail.max == max(values) and tail.n == 20
        assert t[f"collisions_{kind}"].mean == pytest.approx(sum(values) / 20)
    # p95 of the robot collisions: rank 18.05 of 0..19, between 4 and 37.
    assert t["collisions_robot_tail"].p95 == pytest.approx(4 + 0.05 * (37 - 4))
    # The report's collision table: the mean beside median / p95 / max, kind by kind.
    lines = report_module._method_section(table)
    header = next(line for line in lines if "robot: median / p95 / max" in line)
    assert header.startswith("| method | wall: mean | wall: median / p95 / max | obstacle: mean")
    row = lines[lines.index(header) + 2]
    assert row == (
        f"| `astar` | {t['collisions_wall'].text(2)} | 1 / 1 / 1 "
        f"| {t['collisions_obstacle'].text(2)} | 0 / 3.1 / 5 "
        f"| {t['collisions_robot'].text(2)} | 0 / 5.65 / 37 |"
    )


# -- situation classes -----------------------------------------------------------------------------


def _metrics(search_range: int, mean_path: float) -> EpisodeMetrics:
    fields = {f.name: 0 for f in dataclasses.fields(EpisodeMetrics)}
    return EpisodeMetrics(**{**fields, "search_range": search_range, "mean_path_length": mean_path})


def _reference(has_obstacles, learned_path, planner_path, learned_range, planner_range) -> int:
    if not has_obstacles:
        return 3
    if learned_path is not None and learned_path == planner_path:
        return 4
    return 1 if 10 * learned_range < 9 * planner_range else 2


# A mean path: NaN (nobody home) or a mean of a few integer path lengths.
paths = st.one_of(
    st.none(),
    st.builds(Fraction, st.integers(0, 60), st.integers(1, 4)),
)
pair = st.tuples(
    st.booleans(), paths, paths, st.integers(0, 400), st.integers(0, 400), st.booleans()
)


@settings(max_examples=200, deadline=None)
@given(st.lists(pair, min_size=1, max_size=30))
def test_situation_classes_agrees_with_situation_class_and_the_definition(pairs):
    def as_float(path):
        return NAN if path is None else float(path)

    obstacles, learned, planner, l_range, p_range = [], [], [], [], []
    for has, l_path, p_path, lr, pr, same in pairs:
        p_path = l_path if same else p_path  # equal mean paths are common
        obstacles.append(has)
        learned.append(l_path)
        planner.append(p_path)
        l_range.append(lr)
        p_range.append(pr)
    vector = situation_classes(
        np.array(obstacles),
        np.array([as_float(p) for p in learned]),
        np.array([as_float(p) for p in planner]),
        np.array(l_range),
        np.array(p_range),
    )
    assert vector.dtype == np.int64 and vector.shape == (len(pairs),)
    for k in range(len(pairs)):
        one = situation_class(
            obstacles[k],
            _metrics(l_range[k], as_float(learned[k])),
            _metrics(p_range[k], as_float(planner[k])),
        )
        assert one == vector[k]
        expected = _reference(obstacles[k], learned[k], planner[k], l_range[k], p_range[k])
        assert vector[k] == expected


def test_situation_class_of_one_pair():
    assert situation_class(False, _metrics(1, 5.0), _metrics(100, 9.0)) == 3
    assert situation_class(True, _metrics(1, 5.0), _metrics(100, 5.0)) == 4
    assert situation_class(True, _metrics(89, 6.0), _metrics(100, 5.0)) == 1
    assert situation_class(True, _metrics(90, 6.0), _metrics(100, 5.0)) == 2
    assert situation_class(True, _metrics(10, NAN), _metrics(100, NAN)) == 1
    # Means of the same lengths added in another order are the same mean path.
    a = float(np.mean([0.1, 0.2, 0.3]))
    b = float(np.mean([0.3, 0.1, 0.2]))
    assert situation_class(True, _metrics(10, a), _metrics(100, b)) == 4


# -- write_report on real sweeps -------------------------------------------------------------------

EXPERIMENT = """\
name = "{name}"
description = "a tiny {name} sweep"
base_seed = 11
chunk_episodes = 2

[[envs]]
id = "{env_id}"

[methods]
{planner} = "{planner}"
dqn = "dqn:{checkpoint}"

[report]
planner = "{planner}"
learned = "dqn"

[sizes.quick]
maps = 3
runs = 2
"""


def _experiment(folder: Path, name: str, env_id: str, planner: str, checkpoint: str):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(
        EXPERIMENT.format(
            name=name, env_id=env_id, planner=planner, checkpoint=ROOT / "checkpoints" / checkpoint
        ),
        encoding="utf-8",
    )
    return load_experiment(path)


def _sweep_of(tmp_path_factory, name: str, env_id: str, planner: str, checkpoint: str) -> Path:
    folder = tmp_path_factory.mktemp(name)
    experiment = _experiment(folder, name, env_id, planner, checkpoint)
    sweep(experiment, out=folder / "out", workers=1, progress=False, record=False)
    return folder / "out"


@pytest.fixture(scope="module")
def static_sweep(tmp_path_factory) -> Path:
    return _sweep_of(
        tmp_path_factory, "static", "mrpp/PaperStatic-v0", "astar", "paper_static_shared.pt"
    )


@pytest.fixture(scope="module")
def dynamic_sweep(tmp_path_factory) -> Path:
    return _sweep_of(
        tmp_path_factory, "dynamic", "mrpp/PaperDynamic-v0", "dstar_lite", "paper_dynamic_shared.pt"
    )


def _copy(out: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    return copy


def _assert_png(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == PNG


def test_the_static_report_has_tables_1_to_3_and_its_figures(static_sweep, tmp_path):
    out = _copy(static_sweep, tmp_path)
    path = write_report(out)
    assert path == out / "report.md"
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# Report: static (quick)")
    assert "a tiny static sweep" in text
    assert "complete;" in text and "PARTIAL" not in text
    assert "12 of 12 episodes (100.0%), 48 robot rows" in text
    assert "map seeds 11..13" in text
    for table in ("Table 1", "Table 2", "Table 3"):
        assert f"**{table}:" in text
    assert "Table 4" not in text and "Table 5" not in text
    # Table 1's episode counts are the paired episodes' situations.
    rows, _ = read_results(out)
    episodes = episode_table(rows)
    config_hash = rows["config_hash"][0].as_py()
    pairs = paired_episodes(episodes, "mrpp/PaperStatic-v0", config_hash, "astar", "dqn")
    assert len(pairs["situation"]) == 6
    counts = situation_tables(pairs)
    table1 = text[text.index("**Table 1:") : text.index("**Table 2:")]
    for s, t in counts.items():
        assert f"| {s} | {t['count']} | {t['planner_range'].text(1)} |" in table1
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert figures == ["e00-mrpp_PaperStatic-v0-search-range.png", "robots-home.png"]
    for name in figures:
        _assert_png(out / "figures" / name)
        assert f"(figures/{name})" in text
    # Every method has a row in the method table.
    assert "| `astar` | 6 |" in text and "| `dqn` | 6 |" in text
    assert "| method | wall: mean | wall: median / p95 / max |" in text


def test_the_dynamic_report_has_tables_4_and_5(dynamic_sweep, tmp_path):
    out = _copy(dynamic_sweep, tmp_path)
    text = write_report(out).read_text(encoding="utf-8")
    assert "**Table 4:" in text and "**Table 5:" in text
    assert "Table 1" not in text and "Table 2" not in text and "Table 3" not in text
    rows, _ = read_results(out)
    config_hash = rows["config_hash"][0].as_py()
    pairs = paired_episodes(
        episode_table(rows), "mrpp/PaperDynamic-v0", config_hash, "dstar_lite", "dqn"
    )
    tables = bypass_tables(pairs)
    table4 = text[text.index("**Table 4:") : text.index("**Table 5:")]
    assert f"| first bypass (1) | {tables['table4'][1]['count']} |" in table4
    assert f"| second bypass (2+) | {tables['table4'][2]['count']} |" in table4
    t5 = tables["table5"]
    assert f"| min | {t5['planner']['min']:.0f} | {t5['learned']['min']:.0f} |" in text
    _assert_png(out / "figures" / "e00-mrpp_PaperDynamic-v0-search-range.png")
    _assert_png(out / "figures" / "robots-home.png")


def test_a_partial_folder_is_reported_as_partial(static_sweep, tmp_path):
    out = _copy(static_sweep, tmp_path)
    manifest = json.loads((out / MANIFEST).read_text())
    dropped = sorted(manifest["chunks"])[-1]
    del manifest["chunks"][dropped]
    (out / MANIFEST).write_text(json.dumps(manifest))
    text = write_report(out).read_text(encoding="utf-8")
    assert "PARTIAL: 5 of 6 chunks" in text
    assert "10 of 12 episodes (83.3%), 40 robot rows" in text
    assert "**Table 1:" in text


def test_a_sweep_stopped_after_some_chunks_is_reported_as_far_as_it_goes(tmp_path, monkeypatch):
    experiment = _experiment(
        tmp_path, "static", "mrpp/PaperStatic-v0", "astar", "paper_static_shared.pt"
    )
    played = []
    original = sweep_module.run_chunk

    def stop_after_three(chunk):
        if len(played) == 3:
            raise KeyboardInterrupt
        played.append(chunk)
        return original(chunk)

    monkeypatch.setattr(sweep_module, "run_chunk", stop_after_three)
    with pytest.raises(KeyboardInterrupt):
        sweep(experiment, out=tmp_path / "out", workers=1, progress=False, record=False)
    monkeypatch.undo()
    text = write_report(tmp_path / "out").read_text(encoding="utf-8")
    assert "PARTIAL: 3 of 6 chunks" in text
    assert "6 of 12 episodes (50.0%), 24 robot rows" in text
    rows, _ = read_results(tmp_path / "out")
    pairs = paired_episodes(
        episode_table(rows), "mrpp/PaperStatic-v0", rows["config_hash"][0].as_py(), "astar", "dqn"
    )
    table3 = text[text.index("**Table 3:") :]
    for s, t in situation_tables(pairs).items():
        assert f"| {s} | {t['count']} |" in table3


def test_a_sweep_with_no_finished_chunk_says_so(static_sweep, tmp_path):
    out = _copy(static_sweep, tmp_path)
    manifest = json.loads((out / MANIFEST).read_text())
    manifest["chunks"] = {}
    (out / MANIFEST).write_text(json.dumps(manifest))
    text = write_report(out).read_text(encoding="utf-8")
    assert "PARTIAL: 0 of 6 chunks" in text
    assert "No chunk has finished yet: nothing to report." in text


def test_the_report_command(static_sweep, tmp_path, capsys):
    out = _copy(static_sweep, tmp_path)
    assert main(["report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"report {out / 'report.md'}" in printed
    assert f"figure {out / 'figures' / 'robots-home.png'}" in printed
    assert (out / "report.md").is_file()
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "holds no sweep results" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError):
        write_report(tmp_path / "nothing")


def test_the_report_counts_only_the_chunk_files_it_could_read(static_sweep, tmp_path):
    out = _copy(static_sweep, tmp_path)
    first = sorted((out / "chunks").glob("*.parquet"))[0]
    first.unlink()
    text = write_report(out).read_text()
    assert "PARTIAL" in text


def test_committed_results_keep_their_summaries_in_git():
    """The site's env pages read these: a clean clone must have them (``*.parquet`` is ignored
    but for these)."""
    import shutil
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    for name in ("reference", "lifelong"):
        path = f"experiments/results/{name}/summary.parquet"
        tracked = subprocess.run(
            ["git", "ls-files", "--error-unmatch", path], cwd=root, capture_output=True
        )
        assert tracked.returncode == 0, f"{path} is not committed"
