"""The three rewards (``docs/rules.md``, SPEC section 3), computed per robot per step."""

from __future__ import annotations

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
) -> np.ndarray:
    """Rewards of one step for N robots (``float64 (N,)``; the caller picks the live ones).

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
    """
    if kind == "sparse":
        return np.where(reached, SPARSE_GOAL, 0.0)
    before = np.hypot(*(prev_positions - goals).T)
    after = np.hypot(*(positions - goals).T)
    reward = np.where(before > after, PAPER_PROGRESS, -PAPER_PROGRESS)
    reward = reward + PAPER_ACTION_TERM[relative_actions]
    if kind == "paper_astar":
        goal_reward = PAPER_GOAL * np.minimum(1.0, optimal_lengths / np.maximum(steps, 1))
    else:
        goal_reward = np.full(len(reward), PAPER_GOAL)
    reward = np.where(reached, goal_reward, reward)
    return np.where(collided, PAPER_COLLISION, reward)
