"""``guidance="cost_to_go"``: four channels pointing along shortest paths to the robot's goal."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import mrpp_bench
from mrpp_bench.core.observation import GUIDANCE_CHANNELS
from mrpp_bench.core.search import bfs_distances

MAP = """
.....
.###.
.....
"""


def guided(**overrides):
    return mrpp_bench.make(
        "mrpp/Random-16x16-4r-v0",
        map_kind="ascii",
        map_text=MAP,
        num_robots=1,
        action_set="absolute",
        view="global",
        guidance="cost_to_go",
        **overrides,
    )


def test_the_channels_mark_the_steps_that_bring_the_robot_closer_on_a_golden_map():
    env = guided()
    env.reset(seed=0)
    world = env.unwrapped.world
    world.goals[0] = (2, 2)  # the middle of the bottom row
    channels = env.unwrapped._observer.build(world, np.array([0]))[0][-4:]
    up, down, left, right = (channels[k].astype(int) for k in range(4))
    # From (0, 0) the way is down the left side; from (0, 2) both ways are equally long.
    expected_down = np.array([[1, 0, 0, 0, 1], [1, 0, 0, 0, 1], [0, 0, 0, 0, 0]])
    expected_right = np.array([[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [1, 1, 0, 0, 0]])
    expected_left = np.array([[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [0, 0, 0, 1, 1]])
    np.testing.assert_array_equal(down, expected_down)
    np.testing.assert_array_equal(right[2], expected_right[2])
    np.testing.assert_array_equal(left[2], expected_left[2])
    # Row 0 leads sideways to the corners: (0, 1) left, (0, 3) right, (0, 2) both.
    assert (left[0] == [0, 1, 1, 0, 0]).all() and (right[0] == [0, 0, 1, 1, 0]).all()
    assert not up.any()


@pytest.mark.parametrize("view", ["global", "local"])
def test_every_marked_step_is_one_step_closer_and_every_cell_has_one(view):
    extra = {"view": "local", "view_radius": 3} if view == "local" else {"view": "global"}
    env = mrpp_bench.make("mrpp/Random-16x16-4r-v0", guidance="cost_to_go", **extra)
    obs, _ = env.reset(seed=4)
    world = env.unwrapped.world
    base = env.unwrapped.config.num_channels - len(GUIDANCE_CHANNELS)
    for k, agent in enumerate(env.possible_agents):
        dist = bfs_distances(world.obstacles, tuple(world.goals[k]))
        r0 = world.positions[k, 0] - 3 if view == "local" else 0
        c0 = world.positions[k, 1] - 3 if view == "local" else 0
        channels = obs[agent][base:]
        for a, b in np.ndindex(channels.shape[1:]):
            r, c = r0 + a, c0 + b
            inside = 0 <= r < dist.shape[0] and 0 <= c < dist.shape[1]
            here = dist[r, c] if inside else -1
            marked = [d for d in range(4) if channels[d, a, b]]
            if here <= 0:
                assert not marked, (agent, r, c)
                continue
            assert marked, (agent, r, c)  # a reachable cell always has a way closer
            for d in marked:
                dr, dc = ((-1, 0), (1, 0), (0, -1), (0, 1))[d]
                assert dist[r + dr, c + dc] == here - 1


def test_guidance_passes_the_parallel_api_test_and_keeps_default_hashes():
    parallel_api_test(
        mrpp_bench.make("mrpp/Moving-16x16-4r-v0", guidance="cost_to_go"), num_cycles=40
    )
    default = mrpp_bench.make("mrpp/Random-16x16-4r-v0").config
    assert "guidance" not in default.to_json()
    assert default.replace(guidance="cost_to_go").config_hash() != default.config_hash()
    assert default.replace(guidance="cost_to_go").num_channels == default.num_channels + 4


def test_guidance_leaves_the_episode_as_it_is():
    plain = mrpp_bench.make("mrpp/PaperDynamic-v0")
    guided_env = mrpp_bench.make("mrpp/PaperDynamic-v0", guidance="cost_to_go")
    a, _ = plain.reset(seed=2)
    b, _ = guided_env.reset(seed=2)
    rng = np.random.default_rng(1)
    while plain.agents:
        for agent in a:
            np.testing.assert_array_equal(a[agent], b[agent][: a[agent].shape[0]])
        actions = {agent: int(rng.integers(5)) for agent in plain.agents}
        a, ra, *_ = plain.step(actions)
        b, rb, *_ = guided_env.step(actions)
        assert ra == rb and plain.agents == guided_env.agents
