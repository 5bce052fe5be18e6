"""``reset(seed=run, options={"map_seed": m})``: the map from ``m`` alone, the run from both."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mrpp_bench
from mrpp_bench.core.config import ConfigError
from mrpp_bench.core.scenario import map_for_seed, sample_scenario

# A non-square generated map (12 rows, 20 columns) with moving obstacles, so that a row/column
# mix-up or a forgotten moving-obstacle stream shows.
ENV_ID = "mrpp/Moving-16x16-4r-v0"
SIZE = {"height": 12, "width": 20}


def make_env(**overrides):
    return mrpp_bench.make(ENV_ID, **{**SIZE, **overrides})


def starts(infos) -> tuple:
    return tuple(infos[a]["cell"] for a in sorted(infos))


def goals(infos) -> tuple:
    return tuple(infos[a]["goal"] for a in sorted(infos))


def episode(env, seed, map_seed, steps: int = 12) -> list:
    """Everything an episode shows: reset observations, infos and state, then ``steps`` steps
    of fixed (seeded, not policy-chosen) actions with their observations, rewards, flags, infos
    and state."""
    obs, infos = env.reset(seed=seed, options={"map_seed": map_seed})
    record: list = [sorted(obs), *(obs[a] for a in sorted(obs)), repr(infos), env.state()]
    actions = np.random.default_rng(12345).integers(0, 5, size=(steps, env.config.num_robots))
    for t in range(steps):
        if not env.agents:
            break
        step = {a: int(actions[t, int(a.split("_")[1])]) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(step)
        record += [sorted(obs), *(obs[a] for a in sorted(obs))]
        record += [repr(rewards), repr(terms), repr(truncs), repr(infos), env.state()]
    return record


def assert_same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape
            assert x.tobytes() == y.tobytes()  # bit for bit
        else:
            assert x == y


def test_same_seed_and_map_seed_give_the_same_episode_bit_for_bit():
    first = episode(make_env(), 4, 9)
    assert_same(first, episode(make_env(), 4, 9))
    # The same env, after episodes of other runs and maps in between.
    env = make_env()
    episode(env, 0, 1)
    episode(env, 4, 2)
    assert_same(first, episode(env, 4, 9))
    # A numpy integer map seed is the same map seed.
    assert_same(first, episode(env, 4, np.int64(9)))


def test_the_state_is_drawn_with_rows_and_columns_the_right_way_round():
    env = make_env()
    _, infos = env.reset(seed=2, options={"map_seed": 5})
    state = env.state()
    assert state.shape == (4, 12, 20)
    robots = {tuple(c) for c in np.argwhere(state[2] > 0).tolist()}
    assert robots == set(starts(infos))
    goal_cells = {tuple(c) for c in np.argwhere(state[3] > 0).tolist()}
    assert goal_cells == set(goals(infos))
    expected = map_for_seed(env.config, 5).obstacles
    assert expected.shape == (12, 20)
    assert np.array_equal(state[0] > 0, expected)
    assert not (state[0] > 0)[tuple(np.array(starts(infos)).T)].any()
    # Two moving obstacles (16 // 8) on free cells, off the starts and goals.
    moving = {tuple(c) for c in np.argwhere(state[1] > 0).tolist()}
    assert len(moving) == 2
    assert not any(expected[c] for c in moving)
    assert moving.isdisjoint(robots) and moving.isdisjoint(goal_cells)


def test_runs_on_one_map_share_the_map_and_differ_in_starts():
    env = make_env()
    maps, layouts = [], []
    for run in range(6):
        _, infos = env.reset(seed=run, options={"map_seed": 3})
        maps.append(env.state()[0].copy())
        layouts.append((starts(infos), goals(infos), env.state()[1].tobytes()))
    assert all(np.array_equal(maps[0], m) for m in maps[1:])
    assert np.array_equal(maps[0] > 0, map_for_seed(env.config, 3).obstacles)
    for a, b in itertools.combinations(layouts, 2):
        assert a[0] != b[0]  # starts
        assert a[1] != b[1]  # goals (random goal mode)


def test_different_map_seeds_give_different_maps():
    env = make_env()
    maps = []
    for m in range(6):
        env.reset(seed=0, options={"map_seed": m})
        maps.append(env.state()[0].tobytes())
    assert len(set(maps)) == len(maps)


def test_the_same_run_on_two_maps_gets_unrelated_starts():
    # On open maps every map seed gives the same (empty) map: if the starts came from the run
    # seed alone, run r of map 0 and of map 1 would start from the same cells.
    env = make_env(map_kind="open")
    _, infos0 = env.reset(seed=7, options={"map_seed": 0})
    map0, moving0 = env.state()[0].copy(), env.state()[1].copy()
    _, infos1 = env.reset(seed=7, options={"map_seed": 1})
    assert np.array_equal(map0, env.state()[0])  # the same map
    assert starts(infos0) != starts(infos1)
    assert goals(infos0) != goals(infos1)
    assert not np.array_equal(moving0, env.state()[1])
    # Across many map seeds of one (open) map, run 7 never repeats its starts.
    seen = set()
    for m in range(8):
        _, infos = env.reset(seed=7, options={"map_seed": m})
        seen.add(starts(infos))
    assert len(seen) == 8


def _moving_steps(env, seed: int, map_seed: int, steps: int) -> np.ndarray:
    env.reset(seed=seed, options={"map_seed": map_seed})
    world = env.unwrapped.world
    cells = [world.moving_positions.copy()]
    for _ in range(steps):
        env.step(dict.fromkeys(env.agents, 0))  # every robot stays
        cells.append(world.moving_positions.copy())
    return np.diff(np.array(cells), axis=0)  # (steps, obstacles, 2) moves


def test_the_same_run_on_two_maps_gets_unrelated_moving_obstacle_motion():
    env = make_env(map_kind="open", num_moving=8, max_steps=64)
    # Reference: two runs on one map move their obstacles alike only by chance.
    other_run = np.mean((_moving_steps(env, 7, 0, 40) == _moving_steps(env, 8, 0, 40)).all(axis=2))
    other_map = np.mean((_moving_steps(env, 7, 0, 40) == _moving_steps(env, 7, 1, 40)).all(axis=2))
    assert other_run < 0.5
    assert other_map < 0.5, f"{100 * other_map:.0f}% of the moves are the same on both maps"


def test_map_seed_ignores_the_envs_previous_resets():
    keys = [(0, 1), (1, 0), (2, 1), (0, 0), (1, 1)]
    forward, backward = make_env(), make_env()
    got = {key: episode(forward, *key, steps=4) for key in keys}
    for key in reversed(keys):
        assert_same(episode(backward, *key, steps=4), got[key])
    # Unseeded resets and other maps in between change nothing either.
    env = make_env()
    env.reset(seed=11)
    env.reset()
    env.reset(options={"map_seed": 4})
    assert_same(episode(env, 2, 1, steps=4), got[(2, 1)])


def test_an_unseeded_reset_with_a_map_seed_keeps_the_map_and_continues_the_runs():
    a, b = make_env(), make_env()
    a.reset(seed=3, options={"map_seed": 2})
    b.reset(seed=3, options={"map_seed": 2})
    map_a = a.state()[0].copy()
    _, infos_a = a.reset(options={"map_seed": 2})
    _, infos_b = b.reset(options={"map_seed": 2})
    assert np.array_equal(map_a, a.state()[0])
    assert starts(infos_a) == starts(infos_b)  # the sequence of seed 3, in both


@pytest.mark.parametrize("bad", [-1, np.int64(-2), 1.5, 2.0, "3", True, False, [1]])
def test_a_bad_map_seed_raises_value_error(bad):
    env = make_env()
    with pytest.raises(ValueError, match="map_seed must be an integer >= 0"):
        env.reset(seed=0, options={"map_seed": bad})


def test_a_failed_reset_does_not_consume_the_seed_sequence():
    env, reference = make_env(), make_env()
    env.reset(seed=4)
    reference.reset(seed=4)
    with pytest.raises(ValueError):
        env.reset(options={"map_seed": -1})
    _, infos = env.reset()
    _, expected = reference.reset()
    assert starts(infos) == starts(expected)
    assert np.array_equal(env.state(), reference.state())


def test_map_seed_on_a_movingai_map_raises_config_error(movingai_files):
    map_path, _ = movingai_files
    env = mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(map_path))
    env.reset(seed=0)  # the fixed map itself works
    with pytest.raises(ConfigError, match="map_seed given, but the map of 'movingai' env is fixed"):
        env.reset(seed=0, options={"map_seed": 0})


def test_map_seed_on_an_ascii_map_raises_config_error():
    text = "......\n.#....\n....#.\n......\n"
    env = mrpp_bench.make("mrpp/Random-16x16-4r-v0", map_kind="ascii", map_text=text)
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="'ascii' env is fixed"):
        env.reset(seed=0, options={"map_seed": 3})
    # A bad map seed is still a ValueError (ConfigError is one too) on a fixed map.
    with pytest.raises(ValueError):
        env.reset(seed=0, options={"map_seed": -3})


def test_a_reset_without_the_option_is_unchanged():
    env = make_env()
    obs, infos = env.reset(seed=5)
    state = env.state()
    for options in (None, {}, {"map_seed": None}, {"some_other_option": 1}):
        other = make_env()
        other_obs, other_infos = other.reset(seed=5, options=options)
        assert repr(other_infos) == repr(infos)
        assert other.state().tobytes() == state.tobytes()
        for agent in obs:
            assert obs[agent].tobytes() == other_obs[agent].tobytes()
    # The scenario is the one the seed's scenario stream draws, as before map seeds existed.
    rng = np.random.default_rng(5)
    scenario_seed, _ = rng.bit_generator.seed_seq.spawn(2)
    scenario = sample_scenario(env.config, np.random.default_rng(scenario_seed))
    assert starts(infos) == tuple(map(tuple, scenario.starts.tolist()))
    assert goals(infos) == tuple(map(tuple, scenario.goals.tolist()))
    assert np.array_equal(state[0] > 0, scenario.grid.obstacles)
    # ... and it is not what a map seed gives.
    env.reset(seed=5, options={"map_seed": 0})
    assert not np.array_equal(env.state()[0], state[0])


def test_resets_without_a_map_seed_draw_a_new_map_each_time():
    env = make_env()
    maps = set()
    for run in range(4):
        env.reset(seed=run)
        maps.add(env.state()[0].tobytes())
    assert len(maps) == 4


def test_the_papers_goal_corner_is_free_on_every_map_seed():
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    for m in range(10):
        _, infos = env.reset(seed=0, options={"map_seed": m})
        assert env.state()[0][0, 31] == 0
        assert {info["goal"] for info in infos.values()} == {(0, 31)}
        assert np.array_equal(env.state()[0] > 0, map_for_seed(env.config, m).obstacles)
