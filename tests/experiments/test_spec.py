"""Experiment files: bad ones fail fast, naming the file, the field and its line."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from mrpp_bench.cli import main
from mrpp_bench.experiments.spec import Experiment, ExperimentError, Size, load_experiment
from mrpp_bench.experiments.sweep import check_experiment

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "experiments").glob("*.toml"))
STATIC_CHECKPOINT = ROOT / "checkpoints" / "paper_static_shared.pt"

GOOD = """\
name = "tiny"
base_seed = 3
chunk_episodes = 2

[[envs]]
id = "mrpp/Random-16x16-4r-v0"
overrides = { max_steps = 20 }

[[envs]]
id = "mrpp/Moving-16x16-4r-v0"
overrides = { max_steps = 21 }

[methods]
astar = "astar"
dstar = "dstar_lite"

[report]
planner = "astar"
learned = "dstar"

[sizes.quick]
maps = 2
runs = 2

[sizes.paper]
maps = 3
runs = 1
"""


def line_of(text: str, snippet: str) -> int:
    """The 1-based line of the only line of ``text`` that contains ``snippet``."""
    lines = [n for n, line in enumerate(text.splitlines(), start=1) if snippet in line]
    assert len(lines) == 1, f"{snippet!r} is on lines {lines}"
    return lines[0]


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def edit(old: str, new: str) -> str:
    assert GOOD.count(old) == 1, old
    return GOOD.replace(old, new)


def test_the_good_file_loads_frozen_with_its_fields(tmp_path):
    experiment = load_experiment(write(tmp_path, GOOD))
    assert isinstance(experiment, Experiment)
    assert experiment.name == "tiny" and experiment.base_seed == 3
    assert experiment.chunk_episodes == 2 and experiment.record_episodes == 0
    assert experiment.output_dir == "runs/exp"  # the default: runs/<file stem>
    assert [e.id for e in experiment.envs] == ["mrpp/Random-16x16-4r-v0", "mrpp/Moving-16x16-4r-v0"]
    assert experiment.envs[1].override_dict == {"max_steps": 21}
    assert experiment.methods == (("astar", "astar"), ("dstar", "dstar_lite"))
    assert (experiment.planner, experiment.learned) == ("astar", "dstar")
    assert experiment.size("quick") == Size(2, 2) and experiment.size("paper").episodes == 3
    with pytest.raises(ExperimentError, match=r"size 'full' is not defined.*\[sizes.full\]"):
        experiment.size("full")
    with pytest.raises(dataclasses.FrozenInstanceError):
        experiment.base_seed = 4  # type: ignore[misc]
    assert hash(experiment) == hash(load_experiment(write(tmp_path, GOOD)))


def test_the_fingerprint_follows_what_decides_the_rows(tmp_path):
    fingerprint = load_experiment(write(tmp_path, GOOD)).fingerprint()
    same = [
        edit('name = "tiny"', 'name = "tiny"\ndescription = "other words"'),
        edit("maps = 2", "maps = 7"),
        edit('name = "tiny"', 'name = "tiny"\noutput_dir = "elsewhere"'),
        edit('name = "tiny"', 'name = "tiny"\nrecord_episodes = 3'),
    ]
    for k, text in enumerate(same):
        assert load_experiment(write(tmp_path, text, f"s{k}.toml")).fingerprint() == fingerprint
    other = [
        edit("base_seed = 3", "base_seed = 4"),
        edit("chunk_episodes = 2", "chunk_episodes = 3"),
        edit('dstar = "dstar_lite"', 'dstar = "prioritized"'),
        edit("max_steps = 21", "max_steps = 22"),
    ]
    for k, text in enumerate(other):
        assert load_experiment(write(tmp_path, text, f"o{k}.toml")).fingerprint() != fingerprint


# (text, field named in the message, snippet on the line the message must name, more to match)
BAD_FILES = {
    "unknown top-level field": (
        edit("chunk_episodes = 2", "chunk_episode = 2"),
        "chunk_episode",
        "chunk_episode = 2",
        "unknown field; did you mean 'chunk_episodes'?",
    ),
    "unknown field in sizes.quick": (
        edit("maps = 2", "map = 2"),
        "sizes.quick.map",
        "map = 2",
        "unknown field; did you mean 'maps'?",
    ),
    "maps = 0": (edit("maps = 2", "maps = 0"), "sizes.quick.maps", "maps = 0", "got 0"),
    "maps = 0 in the second size": (
        edit("maps = 3", "maps = 0"),
        "sizes.paper.maps",
        "maps = 0",
        "must be an integer >= 1, got 0",
    ),
    'runs = "2"': (edit("runs = 2", 'runs = "2"'), "sizes.quick.runs", 'runs = "2"', "got '2'"),
    "report label that is not a method": (
        edit('learned = "dstar"', 'learned = "dqn"'),
        "report.learned",
        'learned = "dqn"',
        r"'dqn' is not a method label of this file \(astar, dstar\)",
    ),
    "report with planner only": (
        edit('learned = "dstar"\n', ""),
        "report",
        "[report]",
        "give both planner and learned, or neither",
    ),
    "bad size name": (
        edit("[sizes.quick]", "[sizes.quik]"),
        "sizes.quik",
        "[sizes.quik]",
        r"unknown size \(did you mean 'quick'\?\)",
    ),
    "unknown field of the second env": (
        edit('id = "mrpp/Moving-16x16-4r-v0"', 'id = "mrpp/Moving-16x16-4r-v0"\nseed = 1'),
        "envs[1].seed",
        "seed = 1",
        "unknown field",
    ),
    "empty methods table": (
        edit('astar = "astar"\ndstar = "dstar_lite"\n', ""),
        "methods",
        "[methods]",
        "missing or empty",
    ),
    "bad method label": (
        edit('dstar = "dstar_lite"', '"2nd" = "dstar_lite"'),
        "methods.2nd",
        '"2nd" = "dstar_lite"',
        "a label is a letter",
    ),
    "negative base seed": (
        edit("base_seed = 3", "base_seed = -1"),
        "base_seed",
        "base_seed = -1",
        "must be an integer >= 0, got -1",
    ),
    "boolean chunk_episodes": (
        edit("chunk_episodes = 2", "chunk_episodes = true"),
        "chunk_episodes",
        "chunk_episodes = true",
        "must be an integer >= 1, got True",
    ),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_a_bad_file_names_the_file_the_field_and_its_line(tmp_path, case):
    text, field, snippet, more = BAD_FILES[case]
    path = write(tmp_path, text)
    line = line_of(text, snippet)
    with pytest.raises(ExperimentError) as raised:
        load_experiment(path)
    message = str(raised.value)
    assert message.startswith(f"{path}, line {line}: {field}: "), message
    assert re.search(more, message), message


@pytest.mark.parametrize(
    ("case", "old", "new", "field", "more"),
    [
        (
            "missing envs",
            '[[envs]]\nid = "mrpp/Random-16x16-4r-v0"\noverrides = { max_steps = 20 }\n\n'
            '[[envs]]\nid = "mrpp/Moving-16x16-4r-v0"\noverrides = { max_steps = 21 }\n',
            "",
            "envs",
            r"missing or empty; add \[\[envs\]\]",
        ),
        (
            "missing methods",
            '[methods]\nastar = "astar"\ndstar = "dstar_lite"\n',
            "",
            "methods",
            r"missing or empty; add \[methods\]",
        ),
        (
            "missing sizes",
            "[sizes.quick]\nmaps = 2\nruns = 2\n\n[sizes.paper]\nmaps = 3\nruns = 1\n",
            "",
            "sizes",
            r"missing; add \[sizes.quick\]",
        ),
        (
            "missing maps",
            "[sizes.quick]\nmaps = 2\n",
            "[sizes.quick]\n",
            "sizes.quick.maps",
            "missing",
        ),
    ],
)
def test_a_missing_part_is_named(tmp_path, case, old, new, field, more):
    text = edit(old, new)
    path = write(tmp_path, text)
    with pytest.raises(ExperimentError) as raised:
        load_experiment(path)
    message = str(raised.value)
    if case == "missing maps":  # the line of the table that lacks it
        assert message.startswith(f"{path}, line {line_of(text, '[sizes.quick]')}: {field}: ")
    else:  # nothing in the file to point at
        assert message.startswith(f"{path}: {field}: "), message
    assert re.search(more, message), message


def test_invalid_toml_names_the_file_and_the_line(tmp_path):
    text = edit("maps = 3", "maps = = 3")
    path = write(tmp_path, text)
    with pytest.raises(ExperimentError) as raised:
        load_experiment(path)
    message = str(raised.value)
    assert message.startswith(f"{path}: not valid TOML: ")
    assert f"line {line_of(text, 'maps = = 3')}" in message


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(ExperimentError, match=r"no experiment file .*nope\.toml.*experiments/"):
        load_experiment(tmp_path / "nope.toml")
    with pytest.raises(ExperimentError, match="no experiment file"):
        load_experiment(tmp_path)  # a folder


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_experiment_loads_and_checks(path, monkeypatch):
    monkeypatch.chdir(ROOT)  # checkpoint paths are read from the working folder
    experiment = load_experiment(path)
    assert experiment.name == path.stem
    assert {name for name, _ in experiment.sizes} == {"quick", "paper", "full"}
    labels = [label for label, _ in experiment.methods]
    assert experiment.planner in (None, *labels) and experiment.learned in (None, *labels)
    checked = check_experiment(experiment)
    assert [env["id"] for env in checked["envs"]] == [env.id for env in experiment.envs]
    assert list(checked["methods"]) == labels
    for label, spec in experiment.methods:
        has_sha = "checkpoint_sha256" in checked["methods"][label]
        assert has_sha == spec.startswith("dqn:")


def test_the_paper_files_pair_a_planner_with_the_dqn():
    static = load_experiment(ROOT / "experiments" / "paper_static.toml")
    assert (static.planner, static.learned) == ("astar", "dqn")
    dynamic = load_experiment(ROOT / "experiments" / "paper_dynamic.toml")
    assert (dynamic.planner, dynamic.learned) == ("dstar_lite", "dqn")
    assert [e.id for e in dynamic.envs] == ["mrpp/PaperDynamic-v0"]


# -- check_experiment: what only making the envs and loading the methods shows ------------------

CHECK_CASES = {
    "unknown env id": (
        edit(
            'id = "mrpp/Random-16x16-4r-v0"\noverrides = { max_steps = 20 }\n',
            'id = "mrpp/Random-16x16-4r-v9"\n',
        ),
        "envs[0].id",
        'id = "mrpp/Random-16x16-4r-v9"',
        r"unknown env id 'mrpp/Random-16x16-4r-v9'; the closest ids are mrpp/Random-16x16-4r-v0",
    ),
    "bad override of the second env": (
        edit("max_steps = 21", "max_step = 21"),
        "envs[1].overrides",
        "max_step = 21",
        r"unknown config field\(s\) \['max_step'\]",
    ),
    "override the env does not read": (
        edit("max_steps = 20", "max_blocks = 20"),
        "envs[0].overrides",
        "max_blocks = 20",
        "max_blocks=20 is only read with map_kind='blocks'",
    ),
    "fixed-map env": (
        edit(
            "overrides = { max_steps = 20 }",
            r'overrides = { map_kind = "ascii", map_text = "....\n.#..\n....\n" }',
        ),
        "envs[0].id",
        'id = "mrpp/Random-16x16-4r-v0"',
        "plays a fixed map; sweeps draw maps from map seeds",
    ),
    "missing checkpoint": (
        edit('dstar = "dstar_lite"', 'dstar = "dqn:no/such/checkpoint.pt"'),
        "methods.dstar",
        'dstar = "dqn:no/such/checkpoint.pt"',
        r"checkpoint \S*no/such/checkpoint\.pt does not exist",
    ),
    "checkpoint of another env": (
        edit('dstar = "dstar_lite"', f'dstar = "dqn:{STATIC_CHECKPOINT}"'),
        "methods.dstar",
        f'dstar = "dqn:{STATIC_CHECKPOINT}"',
        r"trained on mrpp/PaperStatic-v0 .* \(mrpp/Random-16x16-4r-v0\)$",
    ),
    "unknown method": (
        edit('dstar = "dstar_lite"', 'dstar = "dstar_lit"'),
        "methods.dstar",
        'dstar = "dstar_lit"',
        "unknown method 'dstar_lit'; did you mean dstar_lite",
    ),
}


@pytest.mark.parametrize("case", list(CHECK_CASES))
def test_check_experiment_names_the_field_and_line_that_does_not_work(tmp_path, case):
    text, field, snippet, more = CHECK_CASES[case]
    path = write(tmp_path, text)
    experiment = load_experiment(path)  # the file's shape is fine
    with pytest.raises(ExperimentError) as raised:
        check_experiment(experiment)
    message = str(raised.value)
    assert message.startswith(f"{path}, line {line_of(text, snippet)}: {field}: "), message
    assert re.search(more, message), message


def test_an_unknown_env_id_with_overrides_names_the_id(tmp_path):
    text = edit('id = "mrpp/Random-16x16-4r-v0"', 'id = "mrpp/Random-16x16-4r-v9"')
    path = write(tmp_path, text)
    with pytest.raises(ExperimentError) as raised:
        check_experiment(load_experiment(path))
    line = line_of(text, 'id = "mrpp/Random-16x16-4r-v9"')
    assert str(raised.value).startswith(f"{path}, line {line}: envs[0].id: unknown env id")


# -- the CLI: a bad file fails with status 2 before any output exists ---------------------------

CLI_CASES = {
    **{f"file: {k}": (v[0], v[1]) for k, v in BAD_FILES.items() if k in ("maps = 0", 'runs = "2"')},
    "file: invalid TOML": (edit("maps = 3", "maps = = 3"), "not valid TOML"),
    "check: unknown env id": (CHECK_CASES["unknown env id"][0], "envs[0].id"),
    "check: bad override": (CHECK_CASES["bad override of the second env"][0], "envs[1].overrides"),
    "check: fixed-map env": (CHECK_CASES["fixed-map env"][0], "plays a fixed map"),
    "check: missing checkpoint": (CHECK_CASES["missing checkpoint"][0], "methods.dstar"),
    "check: foreign checkpoint": (CHECK_CASES["checkpoint of another env"][0], "methods.dstar"),
}


@pytest.mark.parametrize("case", list(CLI_CASES))
def test_the_cli_rejects_a_bad_file_before_making_the_output_folder(tmp_path, capsys, case):
    text, expected = CLI_CASES[case]
    path = write(tmp_path, text)
    out = tmp_path / "results"
    status = main(["sweep", str(path), "--out", str(out), "--workers", "1", "--no-record"])
    err = capsys.readouterr().err
    assert status == 2
    assert err.startswith("mrpp-bench: error: "), err
    assert str(path) in err and expected in err
    assert not out.exists()


def test_the_cli_rejects_a_size_the_file_lacks_and_a_missing_file(tmp_path, capsys):
    path = write(tmp_path, GOOD)
    out = tmp_path / "results"
    assert main(["sweep", str(path), "--size", "full", "--out", str(out), "--no-record"]) == 2
    assert "size 'full' is not defined" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "none.toml"), "--out", str(out)]) == 2
    assert "no experiment file" in capsys.readouterr().err
    assert not out.exists()
