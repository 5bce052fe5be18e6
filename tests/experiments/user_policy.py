"""Users' own policies, loaded by ``--method tests.experiments.user_policy:Class``."""

from __future__ import annotations

import time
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


class CrashingPolicy(PlainPolicy):
    """A bug in the user's ``act``: a ``KeyError`` of its own."""

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        return {}["oops"]


class CrashingResetPolicy(PlainPolicy):
    """A bug in the user's ``reset``."""

    def reset(self, env: Any, observations: dict, infos: dict, seed: int | None = None) -> None:
        raise ValueError("reset went wrong")


class FloatPolicy(PlainPolicy):
    """``act`` returns a float action."""

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, Any]:
        return {agent: 1.5 for agent in self.env.agents}


class OutOfRangePolicy(PlainPolicy):
    """``act`` returns an action outside ``Discrete(5)``."""

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        return {agent: 99 for agent in self.env.agents}


class UnknownAgentPolicy(PlainPolicy):
    """``act`` returns an action for an agent the env does not have."""

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        return super().act(observations, infos) | {"robot_99": 0}


class MissingRobotPolicy(PlainPolicy):
    """``act`` leaves out the first live robot."""

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        actions = super().act(observations, infos)
        del actions[self.env.agents[0]]
        return actions


class SleepyPolicy(WaitingPolicy):
    """Waits, slowly: its first episode in a process takes 0.02 s a step, later ones 1 s a step
    (chunks that are still running when a test interrupts the sweep)."""

    name = "sleepy"
    episodes_in_this_process = 0

    def reset(self, env: Any, observations: dict, infos: dict, seed: int | None = None) -> None:
        super().reset(env, observations, infos, seed)
        type(self).episodes_in_this_process += 1
        self._pause = 0.02 if type(self).episodes_in_this_process == 1 else 1.0

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        time.sleep(self._pause)
        return super().act(observations, infos)
