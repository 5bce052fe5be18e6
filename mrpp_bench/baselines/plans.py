"""Joint plans: validity under the classical MAPF rules and their costs, vectorised.

A plan is ``paths (T+1, N, 2)``: robot ``i``'s cell ``(row, col)`` at every time ``t``. It is
valid when it starts on the starts, ends on the goals, every step is a wait or a move to a
4-neighbour that is free, no two robots share a cell at any time and no two swap cells in one
step. The MovingAI runner checks every plan a solver returns with ``plan_error`` before it
counts it solved; the tests hold an independent checker of their own.
"""

from __future__ import annotations

import numpy as np


def plan_error(
    obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray, paths: np.ndarray
) -> str | None:
    """What makes ``paths`` an invalid classical MAPF plan (the first problem found), or None.

    Args:
        obstacles: ``bool (H, W)`` static obstacles.
        starts, goals: ``(N, 2)`` cells.
        paths: ``(T+1, N, 2)`` cells by time.
    """
    paths = np.asarray(paths, dtype=np.int64)
    starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    n = len(starts)
    if paths.ndim != 3 or paths.shape[1:] != (n, 2) or len(paths) == 0:
        return f"paths of shape {paths.shape}, not (T+1, {n}, 2)"
    if not (paths[0] == starts).all():
        return f"robot {int(np.flatnonzero((paths[0] != starts).any(1))[0])} starts elsewhere"
    if not (paths[-1] == goals).all():
        return f"robot {int(np.flatnonzero((paths[-1] != goals).any(1))[0])} ends off its goal"
    height, width = obstacles.shape
    rows, cols = paths[..., 0], paths[..., 1]
    if (rows < 0).any() or (rows >= height).any() or (cols < 0).any() or (cols >= width).any():
        return "a robot leaves the map"
    if obstacles[rows, cols].any():
        t, i = np.argwhere(obstacles[rows, cols])[0]
        return f"robot {int(i)} on an obstacle at t={int(t)}"
    moves = np.abs(np.diff(paths, axis=0)).sum(axis=2)
    if (moves > 1).any():
        t, i = np.argwhere(moves > 1)[0]
        return f"robot {int(i)} jumps between t={int(t)} and t={int(t) + 1}"
    flat = rows * width + cols  # (T+1, N)
    ordered = np.sort(flat, axis=1)
    shared = (ordered[:, 1:] == ordered[:, :-1]).any(axis=1)
    if shared.any():
        return f"two robots share a cell at t={int(np.flatnonzero(shared)[0])}"
    # A swap: i goes a -> b while j goes b -> a. Key each move by its (from, to) pair and look
    # for the reverse pair among the moves of the same step.
    cells = height * width
    for t in range(1, len(flat)):
        a, b = flat[t - 1], flat[t]
        moving = a != b
        if not moving.any():
            continue
        forward = set((a[moving] * cells + b[moving]).tolist())
        backward = (b[moving] * cells + a[moving]).tolist()
        if any(key in forward for key in backward):
            return f"two robots swap cells between t={t - 1} and t={t}"
    return None


def sum_of_costs(paths: np.ndarray, goals: np.ndarray) -> int:
    """Classical sum of costs: per robot the time from which it stays on its goal."""
    at = (np.asarray(paths) == np.asarray(goals)[None]).all(axis=2)  # (T+1, N)
    away = ~at
    # Last time away from the goal, +1; 0 for a robot on its goal throughout.
    last = np.where(away.any(axis=0), len(at) - np.argmax(away[::-1], axis=0), 0)
    return int(last.sum())
