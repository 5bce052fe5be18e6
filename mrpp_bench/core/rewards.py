"""The three rewards (``docs/rules.md``), computed per robot per step."""

from __future__ import annotations

import math

import numba
import numpy as np

#: Action term of the study's Algorithm 1, indexed by relative action
#: (0 forward, 1 turn left, 2 turn right, 3 turn back, 4 wait).
PAPER_ACTION_TERM = np.array([0.1, -0.1, -0.1, -0.2, -0.2], dtype=np.float64)
PAPER_PROGRESS = 0.2
PAPER_COLLISION = -10.0
PAPER_GOAL = 100.0
SPARSE_GOAL = 1.0


def compute_rewards(
    kind: str,
    prev_positions: np.ndarray,
    positions: np.ndarray,
    goals: np.ndarray,
    relative_actions: np.ndarray,
    collided: np.ndarray,
    reached: np.ndarray,
    steps: np.ndarray,
    optimal_lengths: np.ndarray,
    left: np.ndarray | None = None,
    left_steps: np.ndarray | None = None,
) -> np.ndarray:
    """Rewards of one step for N robots (``float64 (N,)``; the caller picks the live ones).

    Classical MAPF (``on_goal="nothing"``) lets a robot leave its goal and come back: a step
    off the goal (``left``) takes back what the arrival it undoes earned (``-1`` for
    ``sparse``; for ``paper`` and ``paper_astar`` minus that arrival's reward, whose ``T`` is
    ``left_steps``), in place of the step's other terms. So goal rewards telescope: over an
    episode they sum to one arrival's worth if the robot ends on its goal and 0 if not, and
    stepping on and off a goal earns nothing.

    Args:
        kind: ``paper``, ``paper_astar`` or ``sparse``.
        prev_positions: ``(N, 2)`` cells before the step.
        positions: ``(N, 2)`` cells after the step.
        goals: ``(N, 2)`` goal cells.
        relative_actions: ``(N,)`` the action as a relative action (for absolute action sets,
            the move relative to the robot's heading before the step; staying counts as wait).
        collided: ``(N,)`` bool, the robot collided this step.
        reached: ``(N,)`` bool, the robot arrived this step.
        steps: ``(N,)`` steps the robot has taken, this one included (T).
        optimal_lengths: ``(N,)`` L*, the A* length from the robot's start on the static map.
        left: ``(N,)`` bool, the robot stepped off its goal this step (classical MAPF only).
        left_steps: ``(N,)`` the ``steps`` of the arrival that ``left`` undoes.
    """
    if kind == "sparse":
        reward = np.where(reached, SPARSE_GOAL, 0.0)
        if left is not None:
            reward = np.where(left, -SPARSE_GOAL, reward)
        return reward
    reward = _paper_rewards(
        np.asarray(prev_positions, dtype=np.int64),
        np.asarray(positions, dtype=np.int64),
        np.asarray(goals, dtype=np.int64),
        np.asarray(relative_actions, dtype=np.int64),
        np.asarray(collided, dtype=np.bool_),
        np.asarray(reached, dtype=np.bool_),
        np.asarray(steps, dtype=np.int64),
        np.asarray(optimal_lengths, dtype=np.int64),
        kind == "paper_astar",
    )
    if left is not None and left.any():
        k = np.flatnonzero(left)
        value = np.full(len(k), PAPER_GOAL)
        if kind == "paper_astar":
            lengths = np.asarray(optimal_lengths, dtype=np.int64)[k]
            taken = np.maximum(np.asarray(left_steps, dtype=np.int64)[k], 1)
            value = PAPER_GOAL * np.minimum(1.0, lengths / taken)
        reward[k] = -value
    return reward


_ACTION_TERM = PAPER_ACTION_TERM.copy()  # the compiled kernel freezes this copy


@numba.njit(cache=True, nogil=True)
def _paper_rewards(prev, positions, goals, relative, collided, reached, steps, optimal, astar):
    # Compiled (called every step); the same float64 operations, in the same order, as the
    # rule: progress +-0.2, plus the action term; then arrival, then collision override.
    n = prev.shape[0]
    out = np.empty(n, dtype=np.float64)
    for i in range(n):
        before = math.hypot(float(prev[i, 0] - goals[i, 0]), float(prev[i, 1] - goals[i, 1]))
        after = math.hypot(
            float(positions[i, 0] - goals[i, 0]), float(positions[i, 1] - goals[i, 1])
        )
        reward = PAPER_PROGRESS if before > after else -PAPER_PROGRESS
        reward = reward + _ACTION_TERM[relative[i]]
        if reached[i]:
            reward = PAPER_GOAL * min(1.0, optimal[i] / max(steps[i], 1)) if astar else PAPER_GOAL
        if collided[i]:
            reward = PAPER_COLLISION
        out[i] = reward
    return out
