from __future__ import annotations

import pytest


@pytest.fixture
def dqn_batches(monkeypatch):
    """The number of episodes of each ``DQNPolicy.act_together`` or ``act_stacked`` call made
    during the test."""
    from mrpp_bench.agents.policy import DQNPolicy

    calls: list[int] = []
    together = DQNPolicy.act_together

    def counting(policies, observations):
        calls.append(len(policies))
        return together(policies, observations)

    stacked = DQNPolicy.act_stacked

    def counting_stacked(policies, observations, live):
        calls.append(len(policies))
        return stacked(policies, observations, live)

    monkeypatch.setattr(DQNPolicy, "act_together", staticmethod(counting))
    monkeypatch.setattr(DQNPolicy, "act_stacked", staticmethod(counting_stacked))
    return calls
