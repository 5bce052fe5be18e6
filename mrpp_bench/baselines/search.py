"""A* on grids (the compiled loop is ``mrpp_bench.core.search.astar_kernel``).

4-connected moves cost 1 with the Manhattan heuristic; 8-connected moves cost 1 or sqrt(2) with
the octile heuristic and no corner cutting (a diagonal needs both orthogonal cells free), which is
what MovingAI ``.scen`` optimal lengths use. Ties on f go to the larger g, then to the lower cell
index, so results are deterministic. An expansion is a non-stale pop from OPEN, goal included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mrpp_bench.core.search import astar_kernel, reconstruct_path

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True, eq=False)
class SearchResult:
    """Result of one search.

    Attributes:
        path: ``int64 (L, 2)`` cells from start to goal inclusive; empty if there is no path.
        cost: Path cost (moves for 4-connected, octile length for 8-connected); ``inf`` if none.
        expansions: Non-stale pops from OPEN, goal included.
        expanded: ``int64 (expansions, 2)`` the expanded cells in order.
    """

    path: np.ndarray
    cost: float
    expansions: int
    expanded: np.ndarray

    @property
    def found(self) -> bool:
        return len(self.path) > 0


def _cell(obstacles: np.ndarray, cell: tuple[int, int], what: str) -> int:
    r, c = int(cell[0]), int(cell[1])
    height, width = obstacles.shape
    if not (0 <= r < height and 0 <= c < width):
        raise ValueError(f"{what} {cell} is outside the {height}x{width} map")
    if obstacles[r, c]:
        raise ValueError(f"{what} {cell} is an obstacle")
    return r * width + c


def astar(
    obstacles: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    connectivity: int = 4,
) -> SearchResult:
    """Shortest path from ``start`` to ``goal`` on a grid.

    Args:
        obstacles: Boolean ``(H, W)``, True where blocked.
        start: ``(row, col)`` free cell.
        goal: ``(row, col)`` free cell.
        connectivity: 4 (cost 1, Manhattan) or 8 (octile costs, no corner cutting).

    Raises:
        ValueError: for a start or goal outside the map or on an obstacle, or a bad connectivity.
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
    grid = np.ascontiguousarray(obstacles, dtype=np.bool_)
    s, t = _cell(grid, start, "start"), _cell(grid, goal, "goal")
    width = grid.shape[1]
    parent = np.empty(grid.size, dtype=np.int64)
    expanded = np.empty(grid.size, dtype=np.int64)
    cost, count = astar_kernel(grid, s, t, connectivity == 8, parent, expanded)
    order = expanded[:count]
    expanded_cells = np.stack(np.divmod(order, width), axis=1)
    if not math.isfinite(cost):
        return SearchResult(np.zeros((0, 2), dtype=np.int64), math.inf, int(count), expanded_cells)
    flat = np.empty(grid.size, dtype=np.int64)
    flat = flat[: reconstruct_path(parent, s, t, flat)]
    return SearchResult(
        np.stack(np.divmod(flat, width), axis=1), float(cost), int(count), expanded_cells
    )
