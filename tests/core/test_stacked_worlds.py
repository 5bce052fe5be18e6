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

STATE = (
    "positions",
    "headings",
    "live",
    "on_grid",
    "reached",
    "steps",
    "robot_grid",
    "moving_grid",
    "goals",
    "goal_issued",
    "goal_lb",
    "goals_reached",
)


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
    on_goal=st.sampled_from(["remove", "stay", "next"]),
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
            assert not stack.target_count[i].any()  # the kernel's scratch is left zero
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


def moving_config(**changes) -> EnvConfig:
    base = EnvConfig(
        height=6,
        width=9,
        num_robots=3,
        map_kind="open",
        num_moving=1,
        moving_model="random_walk",
        goal_mode="random",
        max_steps=30,
    )
    return base.replace(**changes)


def test_rebinding_a_row_mid_run_keeps_every_world_right_and_frees_the_old_one():
    """A row gets a new world (an env's reset) with more moving obstacles than the stack has
    room for, while the other rows are mid-episode: the stack grows, the other worlds keep
    matching World.step, and the replaced world keeps its final state."""
    config = moving_config()
    alone = make_worlds(config, 3, 2)
    stacked = copy.deepcopy(alone)
    stack = StackedWorlds(config, 2, 6, 9, 3)
    for i, world in enumerate(stacked):
        stack.bind(i, world)
    rng = np.random.default_rng(0)
    everyone = np.ones(2, dtype=bool)
    for _ in range(4):
        directions = rng.integers(-1, 4, size=(2, 3))
        stack.step(directions, everyone)
        for i in range(2):
            alone[i].step(directions[i])
    old = stacked[1]
    final = {name: getattr(old, name).copy() for name in STATE}
    crowded = moving_config(num_moving=3)
    newcomer = make_worlds(crowded, 9, 1)[0]
    twin = copy.deepcopy(newcomer)
    stack.bind(1, newcomer)
    assert stack.moving_positions.shape[1] == 3
    alone[1] = twin
    for _ in range(6):
        directions = rng.integers(-1, 4, size=(2, 3))
        stack.step(directions, everyone)
        for i, (world, mine) in enumerate(zip(alone, (stacked[0], newcomer), strict=True)):
            world.step(directions[i])
            for name in STATE:
                assert np.array_equal(getattr(mine, name), getattr(world, name)), (i, name)
            assert np.array_equal(mine.moving_positions, world.moving_positions), i
    for name in STATE:  # the replaced world no longer follows row 1
        assert np.array_equal(getattr(old, name), final[name]), name
        assert not np.shares_memory(getattr(old, name), getattr(stack, name))


def test_bad_shapes_and_double_binding_are_refused_before_anything_changes():
    config = moving_config()
    worlds = make_worlds(config, 0, 2)
    stack = StackedWorlds(config, 2, 6, 9, 3)
    stack.bind(0, worlds[0])
    with pytest.raises(ValueError, match="bound to row 0 already"):
        stack.bind(1, worlds[0])
    stack.bind(1, worlds[1])
    before = stack.positions.copy(), [w.t for w in worlds], worlds[0].rng.bit_generator.state
    with pytest.raises(ValueError, match=r"directions must be \(2, 3\) and stepping \(2,\)"):
        stack.step(np.zeros((2, 2), dtype=np.int64), np.ones(2, dtype=bool))
    with pytest.raises(ValueError, match=r"got \(2, 3\) and \(1,\)"):
        stack.step(np.zeros((2, 3), dtype=np.int64), np.ones(1, dtype=bool))
    assert np.array_equal(stack.positions, before[0])
    assert [w.t for w in worlds] == before[1]
    assert worlds[0].rng.bit_generator.state == before[2]  # no draws taken
    builder = ObservationBuilder("global", 2, with_ahead=False)
    out = np.zeros((2, 3, *builder.shape(6, 9)), dtype=np.uint8)
    with pytest.raises(ValueError, match=r"robots must be \(2, 3\)"):
        builder.build_stacked(stack, np.ones((1, 3), dtype=bool), out)


@pytest.mark.parametrize(
    "change",
    [
        {"on_goal": "stay"},
        {"on_goal": "next"},
        {"collision": "terminate"},
        {"num_moving": 1, "moving_model": "random_walk"},
    ],
    ids=["on_goal stay", "on_goal next", "collision", "moving_model"],
)
def test_bind_refuses_a_world_for_each_rule_the_stack_steps_by(change):
    # The stack steps every row with its own rules: a world under another one must not join.
    base = EnvConfig(
        height=6, width=9, num_robots=2, map_kind="open", goal_mode="random", num_moving=1
    )
    stack = StackedWorlds(base, 1, 6, 9, 2)
    other = make_worlds(base.replace(**change), 0, 1)[0]
    (name,) = [k for k in change if k != "num_moving"]
    with pytest.raises(ValueError, match=rf"other rules than the stack: {name}="):
        stack.bind(0, other)
    assert stack.worlds[0] is None
