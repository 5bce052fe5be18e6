"""Users' own policies, loaded by ``--method tests.experiments.user_policy:Class``."""

from __future__ import annotations

from typing import Any

from mrpp_bench.baselines.base import Policy

#: The wait action of each action set.
WAIT = {"absolute": 0, "relative": 4}


class WaitingPolicy(Policy):
    """A subclass of the documented base class: every robot waits."""

    name = "waiting"

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        wait = WAIT[self.env.unwrapped.config.action_set]
        return {agent: wait for agent in self.env.agents}


class PlainPolicy:
    """No base class, no ``name``, ``searched`` or ``stats``: only ``reset`` and ``act``."""

    def reset(self, env: Any, observations: dict, infos: dict, seed: int | None = None) -> None:
        self.env = env

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        wait = WAIT[self.env.unwrapped.config.action_set]
        return {agent: wait for agent in self.env.agents}


class ListPolicy(PlainPolicy):
    """``act`` returns a list instead of ``{agent: action}``."""

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> list[int]:  # type: ignore[override]
        return [0 for _ in self.env.agents]


class NoAct:
    """Not a policy: nothing to act with."""

    def reset(self, env: Any, observations: dict, infos: dict, seed: int | None = None) -> None:
        self.env = env


class NeedsArguments(Policy):
    """A policy that cannot be made with no arguments."""

    def __init__(self, weights: str) -> None:
        super().__init__()
        self.weights = weights


NOT_A_CLASS = 3
