"""Animated GIFs of episodes: the ``rgb_array`` frames of every method side by side, step by
step, with a legend (drawn once by matplotlib) and the step counter, written by Pillow (which
matplotlib depends on)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import font_manager
from matplotlib.lines import Line2D
from PIL import Image, ImageDraw, ImageFont

from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.metrics import EpisodeTrace
from mrpp_bench.envs.rendering import (
    FREE_COLOUR,
    MOVING_COLOUR,
    ROBOT_PALETTE,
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


def _legend_handles(agents: list[str], moving: bool = True) -> list[Line2D]:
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

    handles = [square("wall", WALL_COLOUR / 255, WALL_COLOUR / 255)]
    if moving:
        handles.append(
            square("moving obstacle", MOVING_COLOUR / 255, MOVING_COLOUR / 255, marker="o")
        )
    for i, agent in enumerate(agents[:LEGEND_ROBOTS]):
        handles.append(square(agent, robot_colour(i) / 255, robot_colour(i) / 255))
    if len(agents) > LEGEND_ROBOTS:
        handles.append(
            square(f"robot_{LEGEND_ROBOTS} .. robot_{len(agents) - 1}", "none", "none", "")
        )
    handles.append(square("goal (robot's colour)", "white", robot_colour(0) / 255))
    return handles


def _legend_image(agents: list[str], size: tuple[float, float], dpi: int) -> np.ndarray:
    """The legend as an RGBA image of ``size`` inches."""
    fig = plt.figure(figsize=size, dpi=dpi)
    fig.legend(handles=_legend_handles(agents), loc="center left", fontsize=7, frameon=False)
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba()).copy()
    plt.close(fig)
    return image


def _cell_px(height: int, width: int) -> int:
    """Pixels per cell so that a panel is about 320 px across (4 to 20)."""
    return int(min(20, max(4, math.ceil(320 / max(height, width)))))


def write_animation(
    path: str | Path,
    title: str,
    obstacles: np.ndarray,
    traces: Mapping[str, EpisodeTrace],
    on_goal: str,
    fps: int = 5,
    every: int = 1,
) -> Path:
    """Write an animated GIF with one panel per method, one frame every ``every`` steps.

    The panels are the ``rgb_array`` frames (``frame_at``) at a size that suits the map; the
    titles and the legend are drawn once by matplotlib, the step counter on each frame.

    Args:
        path: Output ``.gif`` (written atomically).
        title: Shown above the panels.
        obstacles: The static map, ``(H, W)`` bool.
        traces: Method name to its episode trace (played with the world kept, so moving
            obstacles are in it).
        on_goal: The env's ``on_goal`` rule (whether arrived robots leave the picture).
        fps: Frames per second.
        every: Draw every ``every``-th step (and always the last).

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
    cell = _cell_px(height, width)
    panel_h, panel_w = height * cell, width * cell
    margin, header, caption, legend_w = 10, 26, 20, 180
    top = header + caption
    canvas_w = margin + len(traces) * (panel_w + margin) + legend_w
    canvas_h = top + panel_h + margin
    lefts = [margin + k * (panel_w + margin) for k in range(len(traces))]
    background = _chrome(
        (canvas_h, canvas_w),
        title,
        list(traces),
        lefts,
        header,
        panel_w,
        list(next(iter(traces.values())).robots),
        margin + len(traces) * (panel_w + margin),
        moving=any(len(cells) for trace in traces.values() for cells in trace.moving),
    )
    font = ImageFont.truetype(font_manager.findfont("DejaVu Sans"), 12)
    frames = []
    for step in steps:
        canvas = background.copy()
        for left, trace in zip(lefts, traces.values(), strict=True):
            canvas[top : top + panel_h, left : left + panel_w] = frame_at(
                obstacles, trace, step, on_goal, cell
            )
        image = Image.fromarray(canvas)
        ImageDraw.Draw(image).text(
            (canvas_w - legend_w, 6), f"step {step}/{last}", fill=(0, 0, 0), font=font
        )
        frames.append(np.asarray(image))
    palette = _gif_palette()
    indexed = [_indexed(f, palette) for f in frames]
    with atomic_output(path) as tmp:
        indexed[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=indexed[1:],
            duration=round(1000 / fps),
            loop=0,
        )
    return Path(path)


def _gif_palette() -> np.ndarray:
    """The GIF's 256 colours: every colour a frame's cells use (free, wall, obstacle, the
    robots') exactly, then a grey ramp for the antialiased text."""
    cells = np.concatenate([np.stack([FREE_COLOUR, WALL_COLOUR, MOVING_COLOUR]), ROBOT_PALETTE])
    ramp = np.linspace(0, 255, 256 - len(cells)).round()
    return np.concatenate([cells, np.repeat(ramp[:, None], 3, axis=1)]).astype(np.uint8)


def _indexed(frame: np.ndarray, palette: np.ndarray) -> Image.Image:
    """``frame`` as a palette image: a colour in the palette (every cell colour) keeps its
    entry exactly, any other (antialiased text) takes the nearest (Pillow's own quantizer
    rounds the cell colours)."""

    def code(rgb: np.ndarray) -> np.ndarray:
        rgb = rgb.astype(np.int64)
        return (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]

    codes = code(frame.reshape(-1, 3))
    palette_codes = code(palette)
    order = np.argsort(palette_codes, kind="stable")
    ranked = palette_codes[order]
    position = np.minimum(np.searchsorted(ranked, codes), len(ranked) - 1)
    index = order[position]
    other = ranked[position] != codes
    if other.any():
        colours, inverse = np.unique(codes[other], return_inverse=True)
        rgb = np.stack([colours >> 16, (colours >> 8) & 255, colours & 255], axis=1)
        distance = ((rgb[:, None, :] - palette[None].astype(np.int64)) ** 2).sum(axis=-1)
        index[other] = distance.argmin(axis=1)[inverse]
    image = Image.fromarray(index.astype(np.uint8).reshape(frame.shape[:2]), mode="P")
    image.putpalette(palette.reshape(-1).tolist())
    return image


def _chrome(
    shape: tuple[int, int],
    title: str,
    methods: list[str],
    lefts: list[int],
    header: int,
    panel_w: int,
    agents: list[str],
    legend_left: int,
    moving: bool,
) -> np.ndarray:
    """The still parts of every frame (title, method names, legend) as an RGB image."""
    dpi = 100
    height, width = shape
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    fig.text(10 / width, 1 - 6 / height, title, fontsize=9, va="top")
    for method, left in zip(methods, lefts, strict=True):
        fig.text(
            (left + panel_w / 2) / width,
            1 - (header + 2) / height,
            method,
            fontsize=9,
            ha="center",
            va="top",
        )
    fig.legend(
        handles=_legend_handles(agents, moving),
        loc="center left",
        bbox_to_anchor=(legend_left / width, 0.5),
        fontsize=7,
        frameon=False,
    )
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image
