"""The share of robots home over held-out episodes: how the learning tests judge a policy."""

from __future__ import annotations

import numpy as np

from mrpp_bench.rollout import run_episode

#: The first seed no training in the tests uses.
HELD_OUT = 2_000_000


def robots_home(env_id: str, policy, episodes: int = 20) -> float:
    """Mean over ``episodes`` held-out episodes of the share of robots that reached their goal."""
    seeds = range(HELD_OUT, HELD_OUT + episodes)
    return float(np.mean([run_episode(env_id, policy, s).episode.reached_fraction for s in seeds]))
