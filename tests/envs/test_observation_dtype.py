"""``observation_dtype="uint8"``: the same episode, observations as 0/255 bytes in their space."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import mrpp_bench
from mrpp_bench.core.config import ConfigError


@pytest.mark.parametrize("env_id", ["mrpp/Moving-16x16-4r-v0", "mrpp/PaperDynamic-v0"])
def test_uint8_observations_are_the_float_ones_times_255_step_by_step(env_id):
    floats = mrpp_bench.make(env_id)
    uints = mrpp_bench.make(env_id, observation_dtype="uint8")
    space = uints.observation_space("robot_0")
    assert space.dtype == np.uint8 and space.high.max() == 255
    a, _ = floats.reset(seed=5)
    b, _ = uints.reset(seed=5)
    rng = np.random.default_rng(0)
    while True:
        assert a.keys() == b.keys()
        for agent in a:
            assert b[agent].dtype == np.uint8 and space.contains(b[agent])
            np.testing.assert_array_equal(b[agent], (a[agent] * 255).astype(np.uint8))
        if not floats.agents:
            break
        actions = {agent: int(rng.integers(5)) for agent in floats.agents}
        a, ra, *_ = floats.step(actions)
        b, rb, *_ = uints.step(actions)
        assert ra == rb
    assert uints.agents == []


def test_uint8_env_passes_the_parallel_api_test():
    parallel_api_test(
        mrpp_bench.make("mrpp/Random-16x16-4r-v0", observation_dtype="uint8"), num_cycles=40
    )


def test_default_dtype_keeps_the_config_hash_and_another_dtype_is_refused():
    default = mrpp_bench.make("mrpp/Random-16x16-4r-v0").config
    assert "observation_dtype" not in default.to_json()  # earlier results keep their hashes
    uint8 = default.replace(observation_dtype="uint8")
    assert uint8.config_hash() != default.config_hash()
    with pytest.raises(ConfigError, match="observation_dtype"):
        default.replace(observation_dtype="float16")
