"""Slow checks (``make test-slow``): many seeded episodes of every generated id."""

from __future__ import annotations

import numpy as np
import pytest

import mrpp_bench
from tests.envs.test_properties import assert_bodies_apart

IDS = [env_id for env_id in mrpp_bench.registered_ids() if env_id != "mrpp/MovingAI-v0"]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", IDS)
def test_many_random_episodes_keep_bodies_apart(env_id):
    env = mrpp_bench.make(env_id)
    rng = np.random.default_rng(0)
    for seed in range(20):
        env.reset(seed=seed)
        steps = 0
        while env.agents:
            actions = dict(
                zip(env.agents, rng.integers(0, 5, len(env.agents)).tolist(), strict=True)
            )
            env.step(actions)
            steps += 1
            assert_bodies_apart(env.world)
        assert steps <= env.config.max_steps
