"""Animated GIFs of episodes: the ``rgb_array`` frames of every method side by side, step by
step, with a legend (matplotlib's ``FuncAnimation`` and its Pillow writer)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.lines import Line2D

from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.metrics import EpisodeTrace
from mrpp_bench.envs.rendering import (
    MOVING_COLOUR,
    WALL_COLOUR,
    paint_frame,
    robot_colour,
)

#: Robots named one by one in the legend (beyond this the legend gives the symbols only).
LEGEND_ROBOTS = 8


def frame_at(
    obstacles: np.ndarray, trace: EpisodeTrace, step: int, on_goal: str, cell_px: int = 8
) -> np.ndarray:
    """The ``rgb_array`` frame of ``trace`` after ``step`` steps (0: the reset).

    A robot that reached its goal leaves the picture from its arrival on with
    ``on_goal="remove"`` and stays there otherwise; a goal is drawn while its robot is on its
    way (lifelong: the robot's goal at that step), as ``render_mode="rgb_array"`` does.
    """
    cells, ids, goals, goal_ids = [], [], [], []
    for i, robot in enumerate(trace.robots.values()):
        last = len(robot.cells) - 1
        arrived = robot.reached and step >= last and not robot.goal_cells
        if not (arrived and on_goal == "remove"):
            cells.append(robot.cells[min(step, last)])
            ids.append(i)
        if robot.goal_cells:  # lifelong: the goal of that step
            goals.append(robot.goal_cells[min(step, len(robot.goal_cells) - 1)])
            goal_ids.append(i)
        elif not arrived:
            goals.append(robot.goal)
            goal_ids.append(i)
    moving = trace.moving[min(step, len(trace.moving) - 1)] if trace.moving else np.zeros((0, 2))
    return paint_frame(
        obstacles,
        moving,
        np.array(cells, dtype=np.int64).reshape(-1, 2),
        np.array(ids, dtype=np.int64),
        np.array(goals, dtype=np.int64).reshape(-1, 2),
        np.array(goal_ids, dtype=np.int64),
        cell_px,
    )


def _legend_handles(agents: list[str]) -> list[Line2D]:
    def square(label: str, face, edge, marker: str = "s") -> Line2D:
        return Line2D(
            [],
            [],
            marker=marker,
            linestyle="none",
            markersize=9,
            markerfacecolor=face,
            markeredgecolor=edge,
            markeredgewidth=2,
            label=label,
        )

    handles = [
        square("wall", WALL_COLOUR / 255, WALL_COLOUR / 255),
        square("moving obstacle", MOVING_COLOUR / 255, MOVING_COLOUR / 255, marker="o"),
    ]
    for i, agent in enumerate(agents[:LEGEND_ROBOTS]):
        handles.append(square(agent, robot_colour(i) / 255, robot_colour(i) / 255))
    if len(agents) > LEGEND_ROBOTS:
        handles.append(square(f"... {len(agents)} robots", "0.6", "0.6"))
    handles.append(square("goal (robot's colour)", "white", robot_colour(0) / 255))
    return handles


def write_animation(
    path: str | Path,
    title: str,
    obstacles: np.ndarray,
    traces: Mapping[str, EpisodeTrace],
    on_goal: str,
    fps: int = 5,
    every: int = 1,
    dpi: int = 80,
) -> Path:
    """Write an animated GIF with one panel per method, one frame every ``every`` steps.

    Args:
        path: Output ``.gif`` (written atomically).
        title: Shown above the panels.
        obstacles: The static map, ``(H, W)`` bool.
        traces: Method name to its episode trace (played with the world kept, so moving
            obstacles are in it).
        on_goal: The env's ``on_goal`` rule (whether arrived robots leave the picture).
        fps: Frames per second.
        every: Draw every ``every``-th step (and always the last).
        dpi: Resolution of the figure.

    Returns:
        ``path``.
    """
    if fps < 1 or every < 1:
        raise ValueError(f"fps={fps}, every={every}: both must be at least 1")
    obstacles = np.asarray(obstacles, dtype=bool)
    height, width = obstacles.shape
    last = max(trace.length for trace in traces.values())
    steps = list(range(0, last + 1, every))
    if steps[-1] != last:
        steps.append(last)
    panels = len(traces)
    scale = 4.0 / max(height, width)
    fig, axes = plt.subplots(
        1, panels, figsize=(max(width * scale, 3.0) * panels + 2.4, height * scale + 0.9)
    )
    axes = np.atleast_1d(axes)
    images = []
    for ax, (method, trace) in zip(axes, traces.items(), strict=True):
        images.append(ax.imshow(frame_at(obstacles, trace, 0, on_goal), interpolation="nearest"))
        ax.set_title(method, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    agents = list(next(iter(traces.values())).robots)
    fig.legend(handles=_legend_handles(agents), loc="center right", fontsize=7, frameon=False)
    heading = fig.suptitle(f"{title}  step 0/{last}", fontsize=9)
    fig.subplots_adjust(left=0.02, right=1 - 2.3 / fig.get_figwidth(), top=0.85, bottom=0.02)

    def draw(step: int):
        for image, trace in zip(images, traces.values(), strict=True):
            image.set_data(frame_at(obstacles, trace, step, on_goal))
        heading.set_text(f"{title}  step {step}/{last}")
        return [*images, heading]

    animation = FuncAnimation(fig, draw, frames=steps, blit=False)
    with atomic_output(path) as tmp:
        # Pillow picks the format from the file name, so write under a .gif name and move it.
        staged = tmp.with_name(tmp.name + ".gif")
        try:
            animation.save(staged, writer=PillowWriter(fps=fps), dpi=dpi)
            staged.replace(tmp)
        finally:
            staged.unlink(missing_ok=True)
    plt.close(fig)
    return Path(path)
