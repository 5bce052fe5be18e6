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
from matplotlib.ticker import FuncFormatter

from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.metrics import EpisodeTrace, episode_metrics, search_area_by_step
from mrpp_bench.envs.rendering import MOVING_COLOUR, robot_colour


def draw_figure(
    path: str | Path,
    title: str,
    obstacles: np.ndarray,
    traces: Mapping[str, EpisodeTrace],
    dpi: int = 120,
) -> Path:
    """Save a PNG with one panel per method.

    Each panel shows static obstacles (grey), the method's search area (yellow: cells its
    planner expanded or its robots visited), moving obstacles' tracks (black dots), each robot's
    path (a line in its colour from a circle at the start) and its goal (an outlined square in
    the same colour), in the colours of ``render_mode="rgb_array"``.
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
            cmap=ListedColormap(["#f5f5f5", "#ffd54f", "#787878"]),
            vmin=0,
            vmax=2,
            interpolation="nearest",
        )
        if trace.moving:
            tracks = np.concatenate(trace.moving)
            if len(tracks):
                ax.scatter(
                    tracks[:, 1],
                    tracks[:, 0],
                    s=4,
                    color=MOVING_COLOUR / 255.0,
                    alpha=0.4,
                    linewidths=0,
                )
        for i, robot in enumerate(trace.robots.values()):
            cells = np.array(robot.cells)
            color = robot_colour(i) / 255.0
            ax.plot(cells[:, 1], cells[:, 0], color=color, linewidth=1.6)
            ax.scatter([cells[0, 1]], [cells[0, 0]], s=40, color=[color], edgecolors="k", zorder=3)
            ax.scatter(
                [robot.goal[1]],
                [robot.goal[0]],
                marker="s",
                s=70,
                facecolors="none",
                edgecolors=[color],
                linewidths=1.8,
                zorder=4,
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


def save_figure(fig: plt.Figure, path: str | Path, title: str | None, dpi: int = 110) -> Path:
    """Title (unless None), lay out and write ``fig`` as a PNG atomically, then free it."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return Path(path)


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    import csv

    if not path.is_file():
        return {}
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {key: np.array([float(r[key]) for r in rows]) for key in rows[0]}


def _rolling(values: np.ndarray, window: int) -> np.ndarray:
    if len(values) < window:
        window = max(len(values), 1)
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="valid")


#: Episodes per epoch in the per-epoch goal-rate curve.
EPOCH_EPISODES = 100


def draw_learning_curves(path: str | Path, run_dir: str | Path, title: str, dpi: int = 110) -> Path:
    """The study's three curves for one training run (``episodes.csv``, ``eval.csv``).

    Panels: score per episode (mean robot return, training policy with exploration, rolling
    mean over 100 episodes), goal-reach rate per episode (same), and per epoch (100 episodes)
    with the greedy evaluations on held-out seeds as points.
    """
    run_dir = Path(run_dir)
    episodes = _read_csv(run_dir / "episodes.csv")
    evals = _read_csv(run_dir / "eval.csv")
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    if episodes:
        x = np.arange(1, len(episodes["score"]) + 1)
        for ax, key, label in ((axes[0], "score", "score"), (axes[1], "reached", "goal rate")):
            ax.plot(x, episodes[key], color="0.8", lw=0.5)
            smooth = _rolling(episodes[key], 100)
            ax.plot(x[len(x) - len(smooth) :], smooth, color="C0")
            ax.set_xlabel("episode")
            ax.set_ylabel(f"{label} per episode (training)")
        epochs = len(episodes["reached"]) // EPOCH_EPISODES
        if epochs:
            per_epoch = episodes["reached"][: epochs * EPOCH_EPISODES].reshape(epochs, -1)
            axes[2].plot(np.arange(1, epochs + 1), per_epoch.mean(axis=1), "o-", label="training")
    if evals:
        frames_per_epoch = None
        if episodes and len(episodes["frame"]) >= EPOCH_EPISODES:
            frames_per_epoch = episodes["frame"][EPOCH_EPISODES - 1]
        if frames_per_epoch:
            axes[2].plot(
                evals["frame"] / frames_per_epoch, evals["reached"], "s--", label="greedy, held out"
            )
    axes[2].set_xlabel(f"epoch ({EPOCH_EPISODES} episodes)")
    axes[2].set_ylabel("goal rate per epoch")
    axes[2].set_ylim(0, 1)
    axes[2].legend(loc="lower right", fontsize=8)
    return save_figure(fig, path, title, dpi)


def draw_curve_comparison(
    path: str | Path,
    groups: Mapping[str, list[Path]],
    title: str,
    bins: int = 40,
    dpi: int = 110,
) -> Path:
    """Mean and spread (min to max over runs) of several runs per group against frames, up to
    the shortest run of the group.

    Panels: training score per episode, training goal rate per episode, greedy goal rate on
    held-out seeds (``eval.csv``).
    """
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for color, (label, runs) in enumerate(groups.items()):
        data = [_read_csv(Path(run) / "episodes.csv") for run in runs]
        data = [d for d in data if d]
        if data:
            last = min(d["frame"][-1] for d in data)
            grid = np.linspace(0, last, bins)
            for ax, key in ((axes[0], "score"), (axes[1], "reached")):
                # Each run: a rolling mean over 50 episodes, read at common frame counts.
                curves = []
                for d in data:
                    smooth = _rolling(d[key], 50)
                    frames = d["frame"][len(d["frame"]) - len(smooth) :]
                    curves.append(np.interp(grid, frames, smooth))
                curves = np.array(curves)
                ax.plot(
                    grid,
                    curves.mean(axis=0),
                    color=f"C{color}",
                    label=f"{label} ({len(data)} runs)",
                )
                ax.fill_between(
                    grid,
                    curves.min(axis=0),
                    curves.max(axis=0),
                    color=f"C{color}",
                    alpha=0.2,
                )
        evals = [_read_csv(Path(run) / "eval.csv") for run in runs]
        evals = [e for e in evals if e]
        if evals:
            n = min(len(e["frame"]) for e in evals)
            frames = evals[0]["frame"][:n]
            values = np.array([e["reached"][:n] for e in evals])
            axes[2].plot(frames, values.mean(axis=0), "o-", color=f"C{color}", label=label)
            axes[2].fill_between(
                frames, values.min(axis=0), values.max(axis=0), color=f"C{color}", alpha=0.2
            )
    for ax, name in zip(
        axes,
        (
            "score per episode (training)",
            "goal rate per episode (training)",
            "greedy goal rate, held-out seeds",
        ),
        strict=True,
    ):
        ax.set_xlabel("frames (world steps)")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
        ax.set_ylabel(name)
        ax.legend(fontsize=8)
    axes[1].set_ylim(0, 1)
    axes[2].set_ylim(0, 1)
    return save_figure(fig, path, title, dpi)
