"""StackedWorlds: many worlds stepped in one call give what World.step gives world by world."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.core.config import EnvConfig
from mrpp_bench.core.observation import ObservationBuilder
from mrpp_bench.core.scenario import sample_scenario
from mrpp_bench.core.world import StackedWorlds, World

STATE = ("positions", "headings", "live", "on_grid", "reached", "steps", "robot_grid")


def make_worlds(config: EnvConfig, seed: int, count: int) -> list[World]:
    worlds = []
    for i in range(count):
        rng = np.random.default_rng([seed, i])
        worlds.append(
            World(config, sample_scenario(config, rng), np.random.default_rng([seed, i, 1]))
        )
    return worlds


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    moving_model=st.sampled_from(["bounce", "random_walk"]),
    on_goal=st.sampled_from(["remove", "stay"]),
    collision=st.sampled_from(["continue", "terminate"]),
    view=st.sampled_from(["global", "local"]),
)
def test_stacked_step_is_world_step_world_by_world(seed, moving_model, on_goal, collision, view):
    # A non-square map (axis mix-ups show), crowded, with a varying count of moving obstacles
    # (the stack grows its room for them as worlds are bound).
    config = EnvConfig(
        height=6,
        width=9,
        num_robots=4,
        map_kind="density",
        density=0.15,
        num_moving=(0, 3),
        moving_model=moving_model,
        on_goal=on_goal,
        collision=collision,
        goal_mode="random",
        max_steps=30,
        view=view,
        view_radius=2,
    )
    count = 5
    alone = make_worlds(config, seed, count)
    stacked_worlds = copy.deepcopy(alone)
    stack = StackedWorlds(config, count, 6, 9, 4)
    for i, world in enumerate(stacked_worlds):
        stack.bind(i, world)
    builder = ObservationBuilder(view, 2, with_ahead=True)
    shape = builder.shape(6, 9)
    rng = np.random.default_rng(seed)
    for t in range(30):
        directions = rng.integers(-1, 4, size=(count, 4))
        stepping = np.array([w.live.any() for w in alone]) & (rng.random(count) < 0.9)
        active = stack.live.copy() & stepping[:, None]
        stack.step(directions, stepping)
        obs = np.full((count, 4, *shape), 7, dtype=np.uint8)
        builder.build_stacked(stack, active, obs)
        for i, world in enumerate(alone):
            mine = stacked_worlds[i]
            if not stepping[i]:
                assert not stack.collision[i].any() and not stack.step_reached[i].any()
                assert not (obs[i] != 7).any()
                continue
            outcome = world.step(directions[i])
            assert np.array_equal(stack.collision[i], outcome.collision), (t, i)
            assert np.array_equal(stack.moved[i], outcome.moved), (t, i)
            assert np.array_equal(stack.step_reached[i], outcome.reached), (t, i)
            for name in STATE:
                assert np.array_equal(getattr(mine, name), getattr(world, name)), (t, i, name)
            assert np.array_equal(mine.moving_positions, world.moving_positions), (t, i)
            assert np.array_equal(mine.moving_dirs, world.moving_dirs), (t, i)
            assert mine.t == world.t
            robots = np.flatnonzero(active[i])
            want = builder.build(world, robots)
            assert np.array_equal(obs[i, robots], want.astype(np.uint8)), (t, i)
            others = np.setdiff1d(np.arange(4), robots)
            assert (obs[i, others] == 7).all()


def test_a_world_of_another_size_or_config_is_refused():
    config = EnvConfig(height=6, width=9, num_robots=2, map_kind="open", goal_mode="random")
    stack = StackedWorlds(config, 2, 6, 9, 2)
    other_size = make_worlds(config.replace(width=8), 0, 1)[0]
    with pytest.raises(ValueError, match=r"6x8 with 2 robots.*6x9 maps with 2 robots"):
        stack.bind(0, other_size)
    other_rules = make_worlds(config.replace(on_goal="stay"), 0, 1)[0]
    with pytest.raises(ValueError, match="other rules"):
        stack.bind(1, other_rules)
    with pytest.raises(ValueError, match="world 0 is not bound"):
        stack.step(np.zeros((2, 2), dtype=np.int64), np.array([True, False]))
