"""Independent reference searches (plain Python) that the compiled planners are checked against."""

from __future__ import annotations

import heapq
import math
from collections import deque

import numpy as np

ORTHOGONAL = ((-1, 0), (1, 0), (0, -1), (0, 1))
DIAGONAL = ((-1, -1), (-1, 1), (1, -1), (1, 1))


def bfs_length(obstacles: np.ndarray, start, goal) -> float:
    height, width = obstacles.shape
    seen = {tuple(start): 0}
    queue = deque([tuple(start)])
    while queue:
        cell = queue.popleft()
        if cell == tuple(goal):
            return float(seen[cell])
        for dr, dc in ORTHOGONAL:
            nxt = (cell[0] + dr, cell[1] + dc)
            inside = 0 <= nxt[0] < height and 0 <= nxt[1] < width
            if inside and not obstacles[nxt] and nxt not in seen:
                seen[nxt] = seen[cell] + 1
                queue.append(nxt)
    return math.inf


def dijkstra_length(obstacles: np.ndarray, start, goal, orthogonal=1.0, diagonal=None) -> float:
    """Dijkstra with 4 moves (``diagonal=None``) or 8 moves without corner cutting."""
    height, width = obstacles.shape
    start, goal = tuple(start), tuple(goal)
    if obstacles[start] or obstacles[goal]:
        return math.inf
    dist = {start: 0.0}
    queue = [(0.0, start)]
    moves = [(dr, dc, orthogonal) for dr, dc in ORTHOGONAL]
    if diagonal is not None:
        moves += [(dr, dc, diagonal) for dr, dc in DIAGONAL]
    while queue:
        d, (r, c) = heapq.heappop(queue)
        if (r, c) == goal:
            return d
        if d > dist[(r, c)]:
            continue
        for dr, dc, w in moves:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < height and 0 <= nc < width) or obstacles[nr, nc]:
                continue
            if dr and dc and (obstacles[r, nc] or obstacles[nr, c]):
                continue
            if d + w < dist.get((nr, nc), math.inf):
                dist[(nr, nc)] = d + w
                heapq.heappush(queue, (d + w, (nr, nc)))
    return math.inf
