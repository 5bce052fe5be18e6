from __future__ import annotations

import pytest


@pytest.fixture
def dqn_batches(monkeypatch):
    """The number of episodes of each ``DQNPolicy.act_together`` call made during the test."""
    from mrpp_bench.agents.policy import DQNPolicy

    calls: list[int] = []
    together = DQNPolicy.act_together

    def counting(policies, observations):
        calls.append(len(policies))
        return together(policies, observations)

    monkeypatch.setattr(DQNPolicy, "act_together", staticmethod(counting))
    return calls
