"""``step()`` after the episode ended, and SuperSuit's vector-env pipeline across episode ends."""

from __future__ import annotations

import numpy as np
import pytest
import supersuit

import mrpp_bench


def test_step_after_the_episode_returns_empty_dicts():
    env = mrpp_bench.make("mrpp/Random-16x16-4r-v0", max_steps=2)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({})
    env.reset(seed=0)
    actions = dict.fromkeys(env.possible_agents, 0)
    for _ in range(2):
        env.step({a: actions[a] for a in env.agents})
    assert env.agents == []
    t = env.world.t
    for sent in ({}, actions):
        assert env.step(sent) == ({}, {}, {}, {}, {})
    assert env.world.t == t, "a step after the end changes nothing"
    with pytest.raises(KeyError, match="unknown agent"):
        env.step({"robot_99": 0})
    obs, _ = env.reset(seed=1)
    assert env.agents == env.possible_agents and set(obs) == set(env.possible_agents)


def test_supersuit_vector_pipeline_runs_through_several_episode_ends():
    max_steps = 3
    env = mrpp_bench.make("mrpp/Random-16x16-4r-v0", max_steps=max_steps)
    num_agents = len(env.possible_agents)
    vec = supersuit.pettingzoo_env_to_vec_env_v1(supersuit.black_death_v3(env))
    vec = supersuit.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="gymnasium")
    assert vec.num_envs == 2 * num_agents
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (vec.num_envs, *env.observation_space("robot_0").shape)
    rng = np.random.default_rng(0)
    ends = np.zeros(2, dtype=int)
    for _ in range(6 * (max_steps + 1)):
        obs, rewards, terms, truncs, _ = vec.step(rng.integers(0, 5, vec.num_envs))
        assert obs.shape[0] == rewards.shape[0] == vec.num_envs
        done = (terms | truncs).reshape(2, num_agents)
        # black_death ends a copy for all its robots at once, then it starts again.
        assert (done.all(axis=1) | ~done.any(axis=1)).all()
        ends += done.all(axis=1)
    # Each episode takes at most max_steps steps plus the empty one that ends it.
    assert (ends >= 6).all()
