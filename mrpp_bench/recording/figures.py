"""Episode figures in the style of the study's Figures 8 to 19: the map, each robot's path and the
method's search area, methods side by side (matplotlib)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.metrics import EpisodeTrace, episode_metrics, search_area_by_step
from mrpp_bench.envs.mrpp_env import ROBOT_PALETTE


def draw_figure(
    path: str | Path,
    title: str,
    obstacles: np.ndarray,
    traces: Mapping[str, EpisodeTrace],
    dpi: int = 120,
) -> Path:
    """Save a PNG with one panel per method.

    Each panel shows static obstacles (dark), the method's search area (yellow: cells its
    planner expanded or its robots visited), moving obstacles' tracks (orange dots), each robot's
    path (a coloured line from a circle at the start), and the goals (green stars).
    """
    obstacles = np.asarray(obstacles, dtype=bool)
    height, width = obstacles.shape
    panels = len(traces)
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 4.6), squeeze=False)
    for ax, (method, trace) in zip(axes[0], traces.items(), strict=True):
        image = np.zeros((height, width), dtype=np.uint8)
        for cells in search_area_by_step(trace):
            image[cells[:, 0], cells[:, 1]] = 1
        image[obstacles] = 2
        ax.imshow(
            image,
            cmap=ListedColormap(["#f5f5f5", "#ffd54f", "#3c3c3c"]),
            vmin=0,
            vmax=2,
            interpolation="nearest",
        )
        if trace.moving:
            tracks = np.concatenate(trace.moving)
            if len(tracks):
                ax.scatter(tracks[:, 1], tracks[:, 0], s=4, c="#ff7f0e", alpha=0.4, linewidths=0)
        for i, robot in enumerate(trace.robots.values()):
            cells = np.array(robot.cells)
            color = ROBOT_PALETTE[i % len(ROBOT_PALETTE)] / 255.0
            ax.plot(cells[:, 1], cells[:, 0], color=color, linewidth=1.6)
            ax.scatter([cells[0, 1]], [cells[0, 0]], s=40, color=[color], edgecolors="k", zorder=3)
        goals = np.array([robot.goal for robot in trace.robots.values()])
        ax.scatter(
            goals[:, 1], goals[:, 0], marker="*", s=140, c="#2ca02c", edgecolors="k", zorder=4
        )
        m = episode_metrics(trace)
        ax.set_title(
            f"{method}\nsearch range {m.search_range}, mean path {m.mean_path_length:.1f}, "
            f"{'all reached' if m.success else f'{m.reached_fraction:.0%} reached'}",
            fontsize=9,
        )
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return Path(path)
