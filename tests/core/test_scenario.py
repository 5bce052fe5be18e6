"""Scenario sampling: a generated scenario never puts a robot on its goal; a ``.scen`` may."""

from __future__ import annotations

import numpy as np
import pytest

from mrpp_bench.core.config import EnvConfig
from mrpp_bench.core.maps import load_ascii_map
from mrpp_bench.core.scenario import sample_scenario

# Tiny maps, where a start drawn on its goal would happen often if it were allowed.
CASES = [
    dict(map_kind="open", height=1, width=2, num_robots=1, goal_mode="random"),
    dict(map_kind="open", height=1, width=2, num_robots=1, goal_mode="upper_right"),
    dict(map_kind="open", height=2, width=3, num_robots=3, goal_mode="random"),
    dict(map_kind="open", height=3, width=2, num_robots=5, goal_mode="upper_right"),
    dict(map_kind="density", height=3, width=4, density=0.3, num_robots=2, goal_mode="random"),
    dict(map_kind="ascii", map_text="..#\n#..", num_robots=2, goal_mode="random"),
]


@pytest.mark.parametrize("fields", CASES)
def test_generated_scenarios_never_start_on_the_goal(fields):
    config = EnvConfig(**fields, max_retries=500)
    fixed = load_ascii_map(config.map_text) if config.map_kind == "ascii" else None
    rng = np.random.default_rng(0)
    for _ in range(200):
        scenario = sample_scenario(config, rng, fixed_map=fixed)
        assert (scenario.starts != scenario.goals).any(axis=1).all()
        assert (scenario.optimal_lengths >= 1).all()
        assert len({tuple(s) for s in scenario.starts.tolist()}) == config.num_robots


def test_a_scen_start_on_its_goal_is_kept_with_length_zero():
    config = EnvConfig(map_kind="ascii", map_text="...\n...", num_robots=2, goal_mode="random")
    starts = np.array([[0, 0], [1, 2]])
    goals = np.array([[0, 0], [0, 2]])
    scenario = sample_scenario(
        config, np.random.default_rng(0), load_ascii_map(config.map_text), (starts, goals)
    )
    assert np.array_equal(scenario.starts, starts) and np.array_equal(scenario.goals, goals)
    assert scenario.optimal_lengths.tolist() == [0, 1]
