"""Every registered id is what its one-line description (``mrpp-bench envs``, the README table)
says: read back from the text and checked against the env it builds."""

from __future__ import annotations

import re

import pytest

import mrpp_bench
from mrpp_bench.envs.presets import ALL_PRESETS

PRESETS = [p for p in ALL_PRESETS if not p.env_id.startswith("mrpp/MovingAI")]


def _number(pattern: str, text: str) -> int | None:
    found = re.search(pattern, text)
    return None if found is None else int(found.group(1))


@pytest.mark.parametrize("preset", PRESETS, ids=lambda p: p.env_id)
def test_the_description_says_what_the_env_is(preset):
    text = preset.description
    env = mrpp_bench.make(preset.env_id)
    config = env.unwrapped.config
    moving_counts = set()
    for seed in range(3):
        env.reset(seed=seed)
        world = env.unwrapped.world
        moving_counts.add(len(world.moving_positions))
    size = re.search(r"(\d+)x(\d+)", text)  # the first one is the map's
    if size is not None:
        assert (world.height, world.width) == tuple(map(int, size.groups()))
    robots = _number(r"(\d+) robots", text) or _number(r"-(\d+)r plus", text)
    if robots is not None:
        assert len(env.possible_agents) == robots
    blocks = _number(r"0-(\d+) blocks", text)
    if blocks is not None:
        assert config.max_blocks == blocks
    like = re.match(r"as (\S+) plus", text)
    if like is not None:  # "as Random-... plus N ...": that id's config but the obstacles
        other = mrpp_bench.make(f"mrpp/{like.group(1)}-v0").unwrapped.config
        fields = {"num_moving": config.num_moving, "moving_model": config.moving_model}
        assert other.replace(**fields) == config
    # Moving obstacles: "N random-walk (moving) obstacles", "a-b bouncing", or none.
    walkers = _number(r"(\d+) random-walk (?:moving )?obstacles", text)
    bouncing = re.search(r"(\d+)-(\d+) bouncing moving obstacles", text)
    if walkers is not None:
        assert moving_counts == {walkers} and config.moving_model == "random_walk"
    elif bouncing is not None:
        low, high = map(int, bouncing.groups())
        assert config.moving_range == (low, high) and config.moving_model == "bounce"
        assert all(low <= k <= high for k in moving_counts)
    else:
        assert moving_counts == {0} and config.moving_range == (0, 0)
    density = re.search(r"density (0\.\d+)", text)
    if density is not None:
        assert config.density == float(density.group(1))
    free = _number(r"\((\d+) free cells\)", text)
    if free is not None:  # exact counts (an approximate one is written "~N")
        assert int((~world.obstacles).sum()) == free
    if "no obstacles" in text:
        assert not world.obstacles.any()
    steps = _number(r"(\d+) steps", text)
    if steps is not None:
        assert config.max_steps == steps
    band = _number(r"(\d+)-wide side bands", text)
    if band is not None:
        assert config.band_width == band
    radius = _number(r"local view r=(\d+)", text)
    if radius is not None:
        assert config.view == "local" and config.view_radius == radius
    rule = (
        "next"
        if text.startswith("lifelong")
        else "stay"
        if "parking" in text
        else "nothing"
        if "classical MAPF" in text
        else "remove"
    )
    assert config.on_goal == rule
