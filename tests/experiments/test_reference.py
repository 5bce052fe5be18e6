"""Per-env method lists, methods that do not apply, the solver metrics in reports, and the
shipped reference experiment."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest

import mrpp_bench
from mrpp_bench.experiments.report import OBSERVATION_ONLY, scaling_groups, write_report
from mrpp_bench.experiments.spec import ExperimentError, load_experiment
from mrpp_bench.experiments.sweep import check_experiment, env_methods, plan_chunks, sweep

ROOT = Path(__file__).resolve().parents[2]

SMALL = """
name = "small"
base_seed = 7
chunk_episodes = 4

[[envs]]
id = "mrpp/Random-16x16-4r-v0"

[[envs]]
id = "mrpp/Moving-16x16-4r-v0"
methods = ["pibt", "lacam"]

[[envs]]
id = "mrpp/Random-16x16-4r-v0"
overrides = {{ num_robots = 2 }}
methods = {methods}

[methods]
pibt = "pibt"
lacam = "lacam@max_iterations=5000"
cbs = "cbs"

[sizes.quick]
maps = 3
runs = 1
"""


def small(tmp_path: Path, methods: str = '["cbs", "pibt"]'):
    path = tmp_path / "small.toml"
    path.write_text(SMALL.format(methods=methods), encoding="utf-8")
    return load_experiment(path)


def test_an_env_runs_the_methods_it_lists_less_those_that_do_not_apply(tmp_path):
    experiment = small(tmp_path)
    chunks = plan_chunks(experiment, "quick")
    by_env = {k: sorted({c.method for c in chunks if c.env_index == k}) for k in range(3)}
    assert by_env == {0: ["cbs", "lacam", "pibt"], 1: ["pibt"], 2: ["cbs", "pibt"]}
    # lacam plans once: on the moving map it is skipped, with the reason.
    reasons = {label: why for label, _, why in env_methods(experiment, 1)}
    assert reasons["pibt"] is None and "moving obstacles" in reasons["lacam"]
    skipped = check_experiment(experiment)["skipped"]
    assert skipped == [
        {"env": "mrpp/Moving-16x16-4r-v0", "method": "lacam", "reason": reasons["lacam"]}
    ]


def test_an_unknown_label_in_an_env_method_list_names_the_field_and_the_labels(tmp_path):
    with pytest.raises(ExperimentError, match=r"envs\[2\].methods: 'pibtt' is not a method"):
        small(tmp_path, '["pibtt"]')
    with pytest.raises(ExperimentError, match=r"envs\[2\].methods: must be a non-empty list"):
        small(tmp_path, "[]")


def test_files_without_env_method_lists_keep_their_fingerprint():
    # Committed results folders resume only if the fingerprint of their file is unchanged.
    experiment = load_experiment(ROOT / "experiments/paper_static.toml")
    manifest = json.loads(
        (ROOT / "experiments/results/paper_static_paper/manifest.json").read_text()
    )
    assert experiment.fingerprint() == manifest["fingerprint"]


def test_the_report_gives_csr_isr_soc_over_lb_and_over_cbs_optimum(tmp_path):
    experiment = small(tmp_path)
    out = tmp_path / "out"
    sweep(experiment, out=out, workers=1, progress=False, record=False)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["skipped"][0]["method"] == "lacam"
    assert all(entry["wall_s"] >= 0 for entry in manifest["chunks"].values())
    report = write_report(out).read_text()
    assert "success (CSR)" in report and "robots home (ISR)" in report
    assert "SoC / LB" in report and "SoC / optimum" in report
    summary = pq.read_table(out / "summary.parquet").to_pylist()
    rows = {(r["env_id"], r["method"]): r for r in summary}
    cbs = rows[("mrpp/Random-16x16-4r-v0", "cbs")]
    # Played in the env, where robots leave at their first arrival, cbs's plan costs at most
    # the optimum it planned (equal when no robot passes over its goal before settling).
    assert cbs["plan_found"] == 1.0
    assert 0.9 < cbs["soc_over_optimal"] <= 1.0
    assert rows[("mrpp/Random-16x16-4r-v0", "lacam")]["soc_over_optimal"] > 0.9
    assert rows[("mrpp/Random-16x16-4r-v0", "pibt")]["episodes"] == 3
    assert math.isnan(rows[("mrpp/Moving-16x16-4r-v0", "pibt")]["soc_over_optimal"])


def test_scaling_groups_gather_ids_that_differ_in_robot_count():
    groups = scaling_groups(
        [
            "mrpp/Maze-31x31-32r-v0",
            "mrpp/Maze-31x31-128r-v0",
            "mrpp/Maze-31x31-64r-v0",
            "mrpp/PaperStatic-v0",
            "mrpp/Rooms-33x33-64r-v0",
        ]
    )
    assert groups == {
        "Maze-31x31": [
            (32, "mrpp/Maze-31x31-32r-v0"),
            (64, "mrpp/Maze-31x31-64r-v0"),
            (128, "mrpp/Maze-31x31-128r-v0"),
        ]
    }


def test_the_reference_experiment_covers_every_generated_id_with_what_applies():
    experiment = load_experiment(ROOT / "experiments/reference.toml")
    classical = load_experiment(ROOT / "experiments/reference_classical.toml")
    ids = {entry.id for entry in experiment.envs}
    lifelong = {i for i in mrpp_bench.registered_ids() if i.startswith("mrpp/Lifelong")}
    fixed = {"mrpp/MovingAI-v0", "mrpp/MovingAI-v1"}
    v1 = {i for i in mrpp_bench.registered_ids() if "MAPF-" in i and i.endswith("-v1")}
    assert ids == set(mrpp_bench.registered_ids()) - fixed - lifelong - v1
    # The classical MAPF ids have their own file, on the same instances.
    assert {entry.id for entry in classical.envs} == v1 and len(v1) == 12
    assert classical.base_seed == experiment.base_seed
    for k, _ in enumerate(classical.envs):
        labels = {label for label, _, why in env_methods(classical, k) if why is None}
        assert {"astar", "prioritized", "pibt", "lacam"} <= labels
    playing: dict[str, set[str]] = {}
    for k, entry in enumerate(experiment.envs):
        # An id may have a second entry (the DQNs that read guidance): only observation options
        # may differ, so its rows stand for the plain id's.
        assert set(dict(entry.overrides)) <= OBSERVATION_ONLY, entry.id
        labels = {label for label, _, why in env_methods(experiment, k) if why is None}
        playing.setdefault(entry.id, set()).update(labels)
    for env_id, labels in playing.items():
        assert {"astar", "prioritized", "pibt", "pibt_state", "cost_to_go"} <= labels, env_id
        if "Moving" in env_id or "Dynamic" in env_id:
            assert "dstar_lite" in labels and "lacam" not in labels
        elif not env_id.startswith("mrpp/Paper"):
            assert "lacam" in labels
    assert {"dqn_random16"} <= playing["mrpp/Random-32x32-16r-v0"]
    assert {"dqn_moving16"} <= playing["mrpp/Moving-32x32-16r-v0"]
    assert experiment.size("paper").maps >= 64


def test_the_lifelong_experiment_covers_every_lifelong_id_with_the_methods_that_follow_goals():
    experiment = load_experiment(ROOT / "experiments/lifelong.toml")
    ids = {entry.id for entry in experiment.envs}
    assert ids == {i for i in mrpp_bench.registered_ids() if i.startswith("mrpp/Lifelong")}
    for k, entry in enumerate(experiment.envs):
        playing = [label for label, _, why in env_methods(experiment, k) if why is None]
        assert {"pibt", "windowed", "astar"} <= set(playing), entry.id
        assert ("dstar_lite" in playing) == ("Moving" in entry.id)


def test_an_id_with_observation_only_overrides_stands_for_the_id_in_the_summary(tmp_path):
    path = tmp_path / "obs.toml"
    path.write_text(
        """
name = "obs"
base_seed = 7
chunk_episodes = 4

[[envs]]
id = "mrpp/Random-16x16-4r-v0"
overrides = { guidance = "cost_to_go" }

[[envs]]
id = "mrpp/Moving-16x16-4r-v0"
overrides = { max_steps = 20 }

[[envs]]
id = "mrpp/Moving-16x16-4r-v0"
methods = ["astar"]

[[envs]]
id = "mrpp/Moving-16x16-4r-v0"
overrides = { guidance = "cost_to_go" }
methods = ["pibt", "astar"]

[methods]
pibt = "pibt"
astar = "astar"

[sizes.quick]
maps = 2
runs = 1
""",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    sweep(load_experiment(path), out=out, workers=1, progress=False, record=False)
    write_report(out)
    summary = pq.read_table(out / "summary.parquet").to_pylist()
    # The guidance channels change what a method sees, not the episode; a step limit does.
    assert {(r["env_id"], r["method"]) for r in summary} == {
        ("mrpp/Random-16x16-4r-v0", "pibt"),
        ("mrpp/Random-16x16-4r-v0", "astar"),
        # Entries of one id with observation-only overrides are merged.
        ("mrpp/Moving-16x16-4r-v0", "astar"),
        ("mrpp/Moving-16x16-4r-v0", "pibt"),
    }


def test_a_family_table_lists_a_method_played_on_one_of_its_ids_only():
    import pyarrow as pa

    from mrpp_bench.experiments.report import family_tables

    row = dict(success=1.0, soc_over_lb=1.25, throughput=None, service_over_lb=None)
    summary = pa.Table.from_pylist(
        [
            {"env_id": "mrpp/Random-32x32-4r-v0", "method": "astar", **row},
            {"env_id": "mrpp/Random-32x32-16r-v0", "method": "astar", **row},
            {"env_id": "mrpp/Random-32x32-16r-v0", "method": "dqn", **row, "success": 0.5},
        ]
    )
    ids = scaling_groups(["mrpp/Random-32x32-4r-v0", "mrpp/Random-32x32-16r-v0"])
    lines = family_tables(summary, ids)
    assert "| `astar` | 100% / 1.25 | 100% / 1.25 |" in lines
    assert "| `dqn` | - | 50% / 1.25 |" in lines


def test_no_two_methods_of_a_figure_share_a_line_style():
    from mrpp_bench.experiments.report import method_styles

    styles = method_styles([f"m{k}" for k in range(40)])
    assert len({tuple(sorted(s.items())) for s in styles.values()}) == 40


def test_a_checkpoint_without_its_guidance_in_a_sweep_is_told_the_overrides_to_add(tmp_path):
    path = tmp_path / "gen.toml"
    body = """
name = "gen"
base_seed = 7

[[envs]]
id = "mrpp/Random-64x64-16r-v0"
{overrides}
[methods]
dqn = "dqn:{root}/checkpoints/random_32x32_16r_demo.pt"

[sizes.quick]
maps = 1
runs = 1
"""
    path.write_text(body.format(overrides="", root=ROOT), encoding="utf-8")
    with pytest.raises(ExperimentError) as caught:
        check_experiment(load_experiment(path))
    assert 'overrides = { guidance = "cost_to_go" }' in str(caught.value)
    fixed = body.format(overrides='overrides = { guidance = "cost_to_go" }', root=ROOT)
    path.write_text(fixed, encoding="utf-8")
    check_experiment(load_experiment(path))  # the hint is the fix
