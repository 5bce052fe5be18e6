"""Animated GIFs: every frame is the env's own ``rgb_array`` frame of that step, under each
``on_goal`` rule, and the CLI writes one GIF with a frame per step."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import mrpp_bench
from mrpp_bench.baselines import make_policy
from mrpp_bench.cli import main
from mrpp_bench.recording.animation import frame_at, write_animation
from mrpp_bench.rollout import run_episode


def _rendered_episode(env_id: str, seed: int, **overrides):
    env = mrpp_bench.make(env_id, render_mode="rgb_array", **overrides)
    frames = []
    result = run_episode(
        env,
        make_policy("pibt"),
        seed,
        env_id,
        on_step=lambda _: frames.append(env.render()),
        keep_world=True,
    )
    env.reset(seed=seed)  # the reset's frame comes first
    frames.insert(0, env.render())
    return env, frames, result


@pytest.mark.parametrize(
    ("env_id", "overrides"),
    [
        ("mrpp/Moving-16x16-4r-v0", {}),  # on_goal="remove": arrived robots leave the picture
        ("mrpp/Moving-16x16-4r-v0", {"on_goal": "stay"}),
        ("mrpp/LifelongRandom-32x32-16r-v0", {"max_steps": 24}),  # goals move on
    ],
)
def test_every_frame_is_the_envs_rgb_array_frame(env_id, overrides):
    env, frames, result = _rendered_episode(env_id, 2, **overrides)
    obstacles = env.state()[0] > 0
    trace = result.trace
    assert len(frames) == trace.length + 1
    if env.config.on_goal != "next":
        assert any(r.reached for r in trace.robots.values())
    for step, frame in enumerate(frames):
        np.testing.assert_array_equal(frame_at(obstacles, trace, step, env.config.on_goal), frame)


def test_gif_frames_keep_the_cells_exact_colours(tmp_path):
    env = mrpp_bench.make("mrpp/Random-32x32-64r-v0", render_mode="rgb_array")
    result = run_episode(env, make_policy("pibt"), 0, keep_world=True)
    obstacles = env.state()[0] > 0
    path = write_animation(tmp_path / "a.gif", "t", obstacles, {"pibt": result.trace}, "remove")
    expected = frame_at(obstacles, result.trace, 0, "remove", 10)  # 32x32 maps: 10 px a cell
    with Image.open(path) as gif:
        frame = np.asarray(gif.convert("RGB"))
    panel = frame[46 : 46 + expected.shape[0], 10 : 10 + expected.shape[1]]
    np.testing.assert_array_equal(panel, expected)


def test_gif_has_a_frame_per_drawn_step(tmp_path):
    env, _, result = _rendered_episode("mrpp/Moving-16x16-4r-v0", 1)
    obstacles = env.state()[0] > 0
    traces = {"pibt": result.trace, "again": result.trace}
    path = write_animation(tmp_path / "a.gif", "t", obstacles, traces, "remove", every=3)
    last = result.trace.length
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == len(range(0, last + 1, 3)) + (last % 3 != 0)
    assert not [p for p in tmp_path.iterdir() if p.name != "a.gif"]  # no temporary left


def test_record_writes_a_gif_and_refuses_gif_options_for_rerun(tmp_path, capsys):
    out = tmp_path / "episode.gif"
    assert (
        main(["record", "--env", "mrpp/Random-16x16-4r-v0", "--method", "astar", "-o", str(out)])
        == 0
    )
    with Image.open(out) as gif:
        assert gif.n_frames > 1
    assert (
        main(
            [
                "record",
                "--env",
                "mrpp/Random-16x16-4r-v0",
                "--fps",
                "3",
                "-o",
                str(tmp_path / "r.rrd"),
            ]
        )
        == 2
    )
    assert "--gif" in capsys.readouterr().err
    assert (
        main(["record", "--env", "mrpp/Random-16x16-4r-v0", "--gif", "-o", str(tmp_path / "r.rrd")])
        == 2
    )
    assert "-o r.gif" in capsys.readouterr().err
