"""A checkpoint's env overrides come back from its file and from the ``--set`` flags that name
them as the values they were, type included (a string ``'1'`` stays a string)."""

from __future__ import annotations

import dataclasses
import json
import shlex

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.agents.checkpoint import (
    EnvSignature,
    SeedSplit,
    load_checkpoint,
    save_checkpoint,
    set_flag,
)
from mrpp_bench.agents.config import load_train_config
from mrpp_bench.cli import build_parser
from tests.agents.conftest import TINY
from tests.test_cli import _first_clash

#: One override of every type an ``[env]`` table or ``--set`` may give (JSON turns a tuple
#: into a list, which reads back as a list).
VALUES = {
    "map_path": "1",  # a string that reads as an int bare
    "map_text": "True",  # ... as a bool
    "map_kind": "(1, 4)",  # ... as a tuple
    "scen_path": "maps/a room.map",  # a plain string with a space
    "name": "it's",  # a quote inside
    "quoted": "'1'",  # quotes of its own
    "num_robots": 3,
    "density": 0.25,
    "negative": -2,
    "single_component": True,
    "seed": None,
    "moving_range": [1, 4],
    "nested": [[0, 1], [2, 3]],
    "empty": "",
    "unhashable": "{[]: 1}",  # literal_eval raises TypeError on it: a plain string
}


def read_back(flag: str) -> tuple[str, object]:
    """What ``mrpp-bench eval --set ...`` makes of a flag as a shell would split it."""
    args = build_parser().parse_args(["eval", "--method", "random", *shlex.split(flag)])
    [(key, value)] = args.set
    return key, value


def same(a: object, b: object) -> bool:
    """Equal with the same types all the way down (``1 == True == 1.0`` does not count)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.parametrize(("name", "value"), list(VALUES.items()))
def test_a_set_flag_reads_back_as_its_value(name, value):
    key, got = read_back(set_flag(name, value))
    assert key == name and same(got, value), (set_flag(name, value), got)


literals = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**6), 10**6)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=12),
    lambda inner: st.lists(inner, max_size=3) | st.tuples(inner, inner),
    max_leaves=6,
)


@settings(max_examples=200, deadline=None)
@given(literals)
def test_every_value_round_trips_through_its_set_flag(value):
    key, got = read_back(set_flag("field", value))
    assert key == "field" and same(got, value), (set_flag("field", value), got)


def test_a_checkpoints_overrides_round_trip_through_the_file_and_their_flags(tmp_path):
    # The strings come from the TOML [env] table (basic strings: JSON's quoting), the rest are
    # put into the loaded config.
    strings = {k: v for k, v in VALUES.items() if isinstance(v, str)}
    table = "".join(f"{name} = {json.dumps(value)}\n" for name, value in strings.items())
    config_path = tmp_path / "run.toml"
    config_path.write_text(TINY.read_text().replace("[env]\n", f"[env]\n{table}", 1))
    config = load_train_config(config_path)
    assert {k: config.env[k] for k in strings} == strings
    config = dataclasses.replace(config, env={**config.env, **VALUES})
    signature = EnvSignature(config.env_id, (6, 7, 7), "absolute", 5, 1)
    path = save_checkpoint(tmp_path / "best.pt", config, signature, {})
    loaded = load_checkpoint(path)
    overrides = loaded.env_overrides
    for name, value in VALUES.items():
        assert same(overrides[name], value), name
        assert same(loaded.config.env[name], value), name
        assert same(read_back(set_flag(name, overrides[name]))[1], value), name


@settings(max_examples=200, deadline=None)
@given(
    st.integers(0, 8), st.integers(0, 8), st.integers(0, 8), st.integers(0, 30), st.integers(0, 12)
)
def test_the_seed_split_reports_the_first_part_any_seed_reaches(gap, train, valid, start, count):
    """Against a seed-by-seed reference, on splits whose training part need not start at 0 (so
    a range may begin before a part and reach into it)."""
    split = SeedSplit(range(gap, gap + train), range(gap + train, gap + train + valid))
    seeds = range(start, start + count)
    assert split.overlap(seeds) == _first_clash(split, seeds)
