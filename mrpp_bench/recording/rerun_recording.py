"""Rerun recordings of episodes: one recording per (env id, seed), one subtree per method.

Layout of a recording (application id ``mrpp-bench``, recording id ``"{env_id}@seed={seed}"``):

- ``/map`` (static): the static map as a ``SegmentationImage`` with an ``AnnotationContext``;
- ``/goals`` (static): the goal cells, each an outlined box in its robot's colour; on lifelong
  ids (``on_goal="next"``), where goals change on arrival, ``/{method}/goals/robot_i`` instead:
  the robot's goal on the ``step`` timeline, in its colour;
- ``/{method}/robots/robot_i``: the robot's cell on the ``step`` timeline (label ``robot_i``);
- ``/{method}/paths/robot_i``: one segment per step (shown accumulated up to the time cursor);
- ``/{method}/obstacles``: the moving obstacles per step;
- ``/{method}/search/new``: cells that joined the method's search area at that step (searched by
  its planner or visited by a robot), shown accumulated; ``/{method}/search/mask``: the
  accumulated search area as an image, at the steps where it grew;
- ``/{method}/reward/robot_i`` and ``/{method}/return/robot_i``: scalars;
- ``/{method}/q/robot_i/action_k``: for learned policies (``dqn:PATH``), the robot's Q value of
  each action at each decision (scalars);
- ``/{method}/metrics`` (static): the episode metrics as a markdown document.

Cell ``(row, col)`` is drawn at pixel ``(x=col+0.5, y=row+0.5)``. Everything is logged with
``send_columns`` (one call per entity per episode), there is no wall-clock timeline, and the
recording id comes from the env id and seed, so the same episodes give the same contents.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.metrics import (
    EpisodeTrace,
    episode_metrics,
    robot_metrics,
    search_area_by_step,
)
from mrpp_bench.envs.rendering import MOVING_COLOUR, WALL_COLOUR, robot_colour

APPLICATION_ID = "mrpp-bench"
TIMELINE = "step"
_MAP_CLASSES = [(0, "free", (245, 245, 245)), (1, "static obstacle", tuple(WALL_COLOUR.tolist()))]
_MASK_CLASSES = [(0, "not searched", (0, 0, 0, 0)), (1, "searched", (255, 200, 0, 110))]


def recording_id(env_id: str, seed: int) -> str:
    """The deterministic recording id of (env id, seed)."""
    return f"{env_id}@seed={seed}"


def _xy(cells: np.ndarray) -> np.ndarray:
    cells = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    return np.stack([cells[:, 1] + 0.5, cells[:, 0] + 0.5], axis=1)


def _accumulating() -> rrb.VisibleTimeRanges:
    return rrb.VisibleTimeRanges(
        timeline=TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )


def default_blueprint(methods: list[str], agents: list[str]) -> rrb.Blueprint:
    """Methods' 2D views side by side, their returns below; paths and search areas accumulate
    up to the time cursor."""
    views = []
    series = []
    for method in methods:
        overrides = {f"/{method}/paths/{agent}": _accumulating() for agent in agents}
        overrides[f"/{method}/search/new"] = _accumulating()
        views.append(
            rrb.Spatial2DView(
                name=method,
                origin="/",
                contents=[
                    "/map",
                    "/goals",
                    f"/{method}/**",
                    f"- /{method}/reward/**",
                    f"- /{method}/return/**",
                    f"- /{method}/metrics",
                ],
                overrides=overrides,
            )
        )
        series.append(rrb.TimeSeriesView(name=f"{method} return", origin=f"/{method}/return"))
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(*views), rrb.Horizontal(*series), row_shares=[3, 1]),
        collapse_panels=True,
    )


def write_recording(
    path: str | Path,
    env_id: str,
    seed: int,
    obstacles: np.ndarray,
    traces: Mapping[str, EpisodeTrace],
) -> Path:
    """Write one ``.rrd`` with every method's episode of (``env_id``, ``seed``).

    Args:
        path: Output file (its folder must exist or be creatable).
        env_id: The env id the episodes ran on.
        seed: Their reset seed.
        obstacles: The static map (``(H, W)`` bool).
        traces: Method name to its episode trace (built with ``keep_world=True`` for moving
            obstacles).
    """
    with atomic_output(path) as tmp:
        _write(tmp, env_id, seed, obstacles, traces)
    return Path(path)


def _write(
    path: Path,
    env_id: str,
    seed: int,
    obstacles: np.ndarray,
    traces: Mapping[str, EpisodeTrace],
) -> None:
    methods = list(traces)
    agents = list(next(iter(traces.values())).robots)
    rec = rr.RecordingStream(
        APPLICATION_ID, recording_id=recording_id(env_id, seed), send_properties=False
    )
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(str(path), default_blueprint=default_blueprint(methods, agents))
    rec.log("/map", rr.AnnotationContext(_MAP_CLASSES), static=True)
    rec.log("/map", rr.SegmentationImage(np.asarray(obstacles, dtype=np.uint8)), static=True)
    first = next(iter(traces.values()))
    if not first.lifelong:
        # Each goal an outlined box in its robot's colour, as in the rgb_array frames.
        goals = np.array([robot.goal for robot in first.robots.values()])
        rec.log(
            "/goals",
            rr.Boxes2D(
                centers=_xy(goals),
                half_sizes=np.full((len(goals), 2), 0.4),
                colors=np.stack([robot_colour(i) for i in range(len(goals))]),
                labels=[f"goal of {agent}" for agent in first.robots],
            ),
            static=True,
        )
    for method, trace in traces.items():
        _log_method(rec, method, trace, np.asarray(obstacles).shape)
    rec.flush()
    rec.disconnect()


def _log_method(
    rec: rr.RecordingStream, method: str, trace: EpisodeTrace, shape: tuple[int, int]
) -> None:
    root = f"/{method}"
    for i, (agent, robot) in enumerate(trace.robots.items()):
        cells = np.array(robot.cells, dtype=np.int64)
        steps = np.arange(len(cells))
        color = robot_colour(i)
        rec.send_columns(
            f"{root}/robots/{agent}",
            indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
            columns=rr.Points2D.columns(
                positions=_xy(cells),
                colors=np.tile(color, (len(cells), 1)),
                labels=[agent] * len(cells),
                radii=np.full(len(cells), 0.4),
            ),
        )
        if len(cells) > 1:
            segments = np.stack([_xy(cells[:-1]), _xy(cells[1:])], axis=1)
            rec.send_columns(
                f"{root}/paths/{agent}",
                indexes=[rr.TimeColumn(TIMELINE, sequence=steps[1:])],
                columns=rr.LineStrips2D.columns(
                    strips=list(segments), colors=np.tile(color, (len(segments), 1))
                ),
            )
        if robot.goal_cells:  # lifelong: the goal moves on at each arrival
            goals = np.array(robot.goal_cells, dtype=np.int64)
            rec.send_columns(
                f"{root}/goals/{agent}",
                indexes=[rr.TimeColumn(TIMELINE, sequence=np.arange(len(goals)))],
                columns=rr.Boxes2D.columns(
                    centers=_xy(goals),
                    half_sizes=np.full((len(goals), 2), 0.4),
                    colors=np.tile(color, (len(goals), 1)),
                    labels=[f"goal of {agent}"] * len(goals),
                ),
            )
        if robot.rewards:
            reward_steps = np.arange(1, len(robot.rewards) + 1)
            rewards = np.array(robot.rewards)
            for name, values in (("reward", rewards), ("return", np.cumsum(rewards))):
                rec.send_columns(
                    f"{root}/{name}/{agent}",
                    indexes=[rr.TimeColumn(TIMELINE, sequence=reward_steps)],
                    columns=rr.Scalars.columns(scalars=values),
                )
    for agent, decisions in trace.q_values.items():
        steps = np.array([step for step, _ in decisions], dtype=np.int64)
        values = np.stack([q for _, q in decisions])
        for k in range(values.shape[1]):
            rec.send_columns(
                f"{root}/q/{agent}/action_{k}",
                indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                columns=rr.Scalars.columns(scalars=values[:, k]),
            )
    if trace.moving:
        counts = [len(m) for m in trace.moving]
        flat = np.concatenate(trace.moving) if sum(counts) else np.zeros((0, 2))
        rec.send_columns(
            f"{root}/obstacles",
            indexes=[rr.TimeColumn(TIMELINE, sequence=np.arange(len(counts)))],
            columns=rr.Points2D.columns(
                positions=_xy(flat),
                colors=np.tile(MOVING_COLOUR, (len(flat), 1)),
                radii=np.full(len(flat), 0.4),
            ).partition(counts),
        )
    _log_search(rec, root, trace, shape)
    _log_metrics(rec, root, trace)


def _log_search(rec: rr.RecordingStream, root: str, trace: EpisodeTrace, shape) -> None:
    new_by_step = search_area_by_step(trace)
    counts = [len(cells) for cells in new_by_step]
    flat = np.concatenate(new_by_step)
    rec.send_columns(
        f"{root}/search/new",
        indexes=[rr.TimeColumn(TIMELINE, sequence=np.arange(len(counts)))],
        columns=rr.Boxes2D.columns(
            centers=_xy(flat),
            half_sizes=np.full((len(flat), 2), 0.5),
            colors=np.tile([255, 200, 0, 90], (len(flat), 1)),
        ).partition(counts),
    )
    # The accumulated mask, only at the steps where it grew.
    grew = [t for t, n in enumerate(counts) if n]
    mask = np.zeros(shape, dtype=np.uint8)
    buffers = []
    for t in grew:
        cells = new_by_step[t]
        mask[cells[:, 0], cells[:, 1]] = 1
        buffers.append(mask.tobytes())
    rec.log(f"{root}/search/mask", rr.AnnotationContext(_MASK_CLASSES), static=True)
    if grew:
        height, width = shape
        fmt = rr.components.ImageFormat(
            width=width, height=height, color_model=None, channel_datatype="U8"
        )
        rec.send_columns(
            f"{root}/search/mask",
            indexes=[rr.TimeColumn(TIMELINE, sequence=np.array(grew))],
            columns=rr.SegmentationImage.columns(buffer=buffers, format=[fmt] * len(grew)),
        )


def _log_metrics(rec: rr.RecordingStream, root: str, trace: EpisodeTrace) -> None:
    episode = episode_metrics(trace).as_dict()
    lines = ["| metric | value |", "|---|---|"]
    lines += [
        f"| {k} | {v:.3f} |" if isinstance(v, float) else f"| {k} | {v} |"
        for k, v in episode.items()
        if k != "decision_ms"
    ]
    lines += [
        "",
        "| robot | reached | steps | path | L* | expansions | replans |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {m.agent} | {m.reached} | {m.steps} | {m.path_length} | {m.optimal_length} | "
        f"{m.expansions} | {m.replans} |"
        for m in robot_metrics(trace)
    ]
    rec.log(
        f"{root}/metrics",
        rr.TextDocument("\n".join(lines), media_type="text/markdown"),
        static=True,
    )
