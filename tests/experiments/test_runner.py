from __future__ import annotations

import pyarrow.parquet as pq
import pytest

from mrpp_bench.experiments.runner import run_episodes, summarize, write_parquet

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
