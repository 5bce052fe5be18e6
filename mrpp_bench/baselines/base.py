"""The base class every method shares: planners here, learned agents, and users' own policies.

A policy is reset on an episode, then asked for one action per live robot each step::

    class MyPolicy(Policy):
        name = "mine"

        def act(self, observations, infos):
            return {agent: 0 for agent in observations}

    mrpp-bench eval --env mrpp/PaperStatic-v0 --method mypackage.mymodule:MyPolicy

Everything a metric needs beyond the env's own infos is optional: ``searched[agent]`` (the
cells the method's planning touched during the last ``act``, for the search range) and
``stats[agent]`` (cumulative expansions, replans and bypasses) default to empty and zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: No cells: what ``searched`` holds for a robot whose method searched nothing.
NO_CELLS = np.zeros((0, 2), dtype=np.int64)


@dataclass
class PlannerStats:
    """Cumulative planning work of one robot over an episode (zeros for methods that plan not)."""

    expansions: int = 0
    replans: int = 0
    bypasses: int = 0


class Policy:
    """A method that acts for every robot of an episode.

    Subclasses implement ``act`` and, when they keep per-episode state, extend ``reset``
    (calling ``super().reset(...)`` first).

    Attributes:
        name: The method's name in results files.
        searched: ``{agent: (k, 2) int array}``, the cells the method touched while deciding the
            last ``act`` (empty for methods that do not search).
        stats: ``{agent: PlannerStats}``, cumulative over the episode.
    """

    name: str = "policy"

    def __init__(self) -> None:
        self.searched: dict[str, np.ndarray] = {}
        self.stats: dict[str, PlannerStats] = {}
        self.env: Any = None

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        """Start an episode of ``env`` (its first observations and infos; ``seed`` for any
        randomness of the method's own)."""
        self.env = env
        self.searched = {agent: NO_CELLS for agent in infos}
        self.stats = {agent: PlannerStats() for agent in infos}

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        """One action per live robot (``env.agents``); ``infos`` holds every robot's latest."""
        raise NotImplementedError(f"{type(self).__name__} must implement act()")
