"""Every registered id: PettingZoo's API test, seeded determinism, cached spaces, rendering."""

from __future__ import annotations

import warnings

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test

import mrpp_bench
from mrpp_bench.envs import MultiRobotGridEnv
from mrpp_bench.envs.registration import PRESETS

IDS = mrpp_bench.registered_ids()
MOVINGAI_IDS = ("mrpp/MovingAI-v0", "mrpp/MovingAI-v1")
GENERATED_IDS = [env_id for env_id in IDS if env_id not in MOVINGAI_IDS]


def make_any(env_id: str, movingai_files, **kwargs) -> MultiRobotGridEnv:
    if env_id in MOVINGAI_IDS:
        map_path, _ = movingai_files
        kwargs.setdefault("map_path", str(map_path))
    return pettingzoo.make("parallel", env_id, **kwargs)


def rollout(env, seed: int, steps: int = 40):
    """Observations, rewards, dones and infos of a seeded episode with seeded random actions."""
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    log = [(obs, infos)]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: int(rng.integers(5)) for a in env.agents}
        log.append(env.step(actions))
    return log


def assert_same(a, b):
    assert type(a) is type(b)
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, tuple | list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    else:
        assert a == b


def test_all_required_ids_are_registered():
    required = {
        "mrpp/PaperStatic-v0",
        "mrpp/PaperDynamic-v0",
        "mrpp/PaperOpen-v0",
        "mrpp/MovingAI-v0",
        "mrpp/MovingAI-v1",
    }
    for size in (16, 32, 64):
        for robots in (4, 16, 64):
            if robots * 8 <= size * size:
                required |= {f"mrpp/Random-{size}x{size}-{robots}r-v0"}
                required |= {f"mrpp/Moving-{size}x{size}-{robots}r-v0"}
    assert required <= set(IDS)
    assert set(IDS) <= set(pettingzoo.parallel_registry)


@pytest.mark.parametrize("env_id", IDS)
def test_parallel_api(env_id, movingai_files):
    env = make_any(env_id, movingai_files)
    assert isinstance(env, pettingzoo.ParallelEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=300)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout(env_id, movingai_files):
    first = rollout(make_any(env_id, movingai_files), seed=11)
    second = rollout(make_any(env_id, movingai_files), seed=11)
    assert_same(first, second)
    # Reusing one env: reset with the same seed replays it too.
    env = make_any(env_id, movingai_files)
    rollout(env, seed=5)
    assert_same(rollout(env, seed=11), first)


@pytest.mark.parametrize("env_id", GENERATED_IDS)
def test_different_seeds_give_different_episodes(env_id):
    env = mrpp_bench.make(env_id)
    env.reset(seed=1)
    state_1, starts_1 = env.state(), env.world.scenario.starts.copy()
    env.reset(seed=2)
    state_2, starts_2 = env.state(), env.world.scenario.starts.copy()
    assert not (np.array_equal(state_1, state_2) and np.array_equal(starts_1, starts_2))
    if PRESETS[env_id].config.map_kind not in ("open", "warehouse"):  # one fixed layout each
        assert not np.array_equal(state_1[0], state_2[0]), "maps should differ"


def test_unseeded_resets_continue_the_seeded_sequence():
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    env.reset(seed=3)
    env.reset()
    after = env.state()
    env.reset(seed=3)
    env.reset()
    assert np.array_equal(env.state(), after)


@pytest.mark.parametrize("env_id", ["mrpp/PaperStatic-v0", "mrpp/Random-32x32-4r-v0"])
def test_spaces_are_cached_and_observations_fit(env_id):
    env = mrpp_bench.make(env_id)
    obs, _ = env.reset(seed=0)
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.observation_space(agent).contains(obs[agent])
    assert env.state_space.contains(env.state())


def test_global_observation_channels():
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    obs, infos = env.reset(seed=4)
    world = env.world
    for i, agent in enumerate(env.possible_agents):
        o = obs[agent]
        assert o.shape == (6, 32, 32)
        assert np.array_equal(o[0], world.obstacles.astype(np.float32))
        r, c = infos[agent]["cell"]
        assert o[3, r, c] == 1 and o[3].sum() == 1
        assert o[2, r, c] == 0 and o[2].sum() == 3
        assert o[4, 0, 31] == 1 and o[4].sum() == 1
        assert infos[agent]["goal"] == (0, 31)
        assert world.positions[i].tolist() == [r, c]


def test_local_view_reads_outside_as_obstacle_and_projects_the_goal():
    env = mrpp_bench.make("mrpp/Random-32x32-4r-v0", action_set="relative")
    obs, infos = env.reset(seed=2)
    for agent in env.possible_agents:
        o = obs[agent]
        assert o.shape == (6, 11, 11)
        (r, c), (gr, gc) = infos[agent]["cell"], infos[agent]["goal"]
        assert o[3, 5, 5] == 1
        for dr in range(-5, 6):
            for dc in range(-5, 6):
                rr, cc = r + dr, c + dc
                outside = not (0 <= rr < 32 and 0 <= cc < 32)
                expect = 1.0 if outside else float(env.world.obstacles[rr, cc])
                assert o[0, dr + 5, dc + 5] == expect
        goal_cell = np.argwhere(o[4] == 1)
        assert goal_cell.tolist() == [[np.clip(gr - r + 5, 0, 10), np.clip(gc - c + 5, 0, 10)]]
        assert o[5].sum() == 1


@pytest.mark.parametrize("mode", ["ansi", "rgb_array"])
def test_render_modes(mode):
    env = mrpp_bench.make("mrpp/PaperDynamic-v0", render_mode=mode)
    env.reset(seed=0)
    frame = env.render()
    if mode == "ansi":
        lines = frame.splitlines()
        assert len(lines) == 34 and all(len(line) == 32 for line in lines[1:33])
        assert lines[33].startswith("legend: ")
        assert sum(line.count("o") for line in lines[1:33]) == len(env.world.moving_positions)
    else:
        assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8


def test_overrides_through_make():
    env = mrpp_bench.make(
        "mrpp/PaperStatic-v0",
        num_robots=2,
        max_steps=10,
        view="local",
        view_radius=3,
        action_set="absolute",
        reward="sparse",
        max_blocks=10,
        num_moving=2,
        collision="terminate",
    )
    obs, _ = env.reset(seed=0)
    assert env.possible_agents == ["robot_0", "robot_1"]
    assert obs["robot_0"].shape == (5, 7, 7)
    assert len(env.world.moving_positions) == 2


def test_truncation_at_max_steps():
    env = mrpp_bench.make("mrpp/PaperStatic-v0", max_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terms, truncs, _ = env.step({a: 4 for a in env.agents})
    assert all(truncs.values()) and not any(terms.values())
    assert env.agents == []


def test_retired_version_names_the_current_one():
    with pytest.raises(pettingzoo.env_registry.exceptions.VersionNotFound, match="v0"):
        pettingzoo.make("parallel", "mrpp/PaperStatic-v9")


def test_every_id_has_a_family_page_in_the_site_navigation():
    from pathlib import Path

    from mrpp_bench.envs.presets import ALL_PRESETS, FAMILY_PAGES, family_of

    nav = (Path(__file__).resolve().parents[2] / "mkdocs.yml").read_text()
    families = {family_of(preset.env_id) for preset in ALL_PRESETS}
    assert families == set(FAMILY_PAGES)
    for slug in FAMILY_PAGES:
        assert f"env/{slug}.md" in nav
    with pytest.raises(ValueError, match="no family"):
        family_of("mrpp/Spiral-9x9-4r-v0")


def test_action_names_the_docs_tables_use_match_the_env_docstring():
    import re

    from mrpp_bench.core.world import ACTION_NAMES
    from mrpp_bench.envs.mrpp_env import MultiRobotGridEnv

    doc = re.sub(r"\s+", " ", MultiRobotGridEnv.__doc__)
    for action_set, names in ACTION_NAMES.items():
        listed = ", ".join(f"{k} {name}" for k, name in enumerate(names))
        assert f"``{action_set}``: {listed}." in doc
