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
        reads_observations: False for a method that decides from ``infos`` and the env
            alone (the suite's planners): evaluation in stacked worlds then builds no
            observations for it, and its ``reset`` and ``act`` get an empty mapping for them.
    """

    name: str = "policy"
    reads_observations: bool = True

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


_OFFSETS = {(-1, 0): 0, (1, 0): 1, (0, -1): 2, (0, 1): 3}
_TURN_LEFT = (2, 3, 1, 0)
_TURN_RIGHT = (3, 2, 0, 1)


def move_to_action(
    cell: tuple[int, int], target: tuple[int, int], heading: int, action_set: str
) -> int:
    """The env action that moves from ``cell`` to the neighbouring ``target`` (or waits).

    ``heading`` is the info code (0 up, 1 down, 2 left, 3 right); it matters for relative
    actions only.
    """
    if target == cell:
        return 0 if action_set == "absolute" else 4
    direction = _OFFSETS[(target[0] - cell[0], target[1] - cell[1])]
    if action_set == "absolute":
        return direction + 1
    h = int(heading)
    if direction == h:
        return 0
    if direction == _TURN_LEFT[h]:
        return 1
    if direction == _TURN_RIGHT[h]:
        return 2
    return 3


#: ``_STEP_DIRECTION[dr + 1, dc + 1]``: the direction code of a unit move (-1: no move).
_STEP_DIRECTION = np.array([[-1, 0, -1], [2, -1, 3], [-1, 1, -1]], dtype=np.int64)
#: ``_RELATIVE[heading, direction]``: the relative action that moves in ``direction``.
_RELATIVE = np.array(
    [
        [
            0 if d == h else 1 if d == _TURN_LEFT[h] else 2 if d == _TURN_RIGHT[h] else 3
            for d in range(4)
        ]
        for h in range(4)
    ],
    dtype=np.int64,
)


def moves_to_actions(
    cells: np.ndarray, targets: np.ndarray, headings: np.ndarray, action_set: str
) -> np.ndarray:
    """``move_to_action`` for many robots at once: ``(n, 2)`` cells and neighbouring (or equal)
    targets, ``(n,)`` headings; returns ``int64 (n,)`` actions."""
    delta = np.asarray(targets, dtype=np.int64) - np.asarray(cells, dtype=np.int64)
    direction = _STEP_DIRECTION[delta[:, 0] + 1, delta[:, 1] + 1]
    stay = direction < 0
    if action_set == "absolute":
        return np.where(stay, 0, direction + 1)
    relative = _RELATIVE[np.asarray(headings, dtype=np.int64), np.maximum(direction, 0)]
    return np.where(stay, 4, relative)
