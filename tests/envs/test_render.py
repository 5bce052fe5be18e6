"""Rendering: ``human`` mode, the text frame's symbols and legend, the ``rgb_array`` palette,
outlined goals and moving-obstacle discs."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import render_test
from pettingzoo.utils import parallel_to_aec

import mrpp_bench
from mrpp_bench.envs import MultiRobotGridEnv
from mrpp_bench.envs.mrpp_env import (
    LEGEND,
    MAP_SYMBOLS,
    OVERFLOW_ROBOT_SYMBOL,
    ROBOT_PALETTE,
    ROBOT_SYMBOLS,
)
from mrpp_bench.envs.rendering import (
    CELL_PX,
    FREE_COLOUR,
    MOVING_COLOUR,
    WALL_COLOUR,
    paint_frame,
)


def test_pettingzoo_render_test_passes_with_human_mode(capsys):
    assert "human" in MultiRobotGridEnv.metadata["render_modes"]

    def env_fn(render_mode=None):
        return parallel_to_aec(mrpp_bench.make("mrpp/Moving-16x16-4r-v0", render_mode=render_mode))

    render_test(env_fn)
    assert "legend:" in capsys.readouterr().out


def test_human_mode_prints_the_text_frame(capsys):
    env = mrpp_bench.make("mrpp/PaperDynamic-v0", render_mode="human")
    text = mrpp_bench.make("mrpp/PaperDynamic-v0", render_mode="ansi")
    for e in (env, text):
        e.reset(seed=3)
        e.step(dict.fromkeys(e.agents, 0))
    capsys.readouterr()
    assert env.render() is None
    assert capsys.readouterr().out == text.render()


def test_robot_symbols_never_look_like_map_symbols():
    assert len(set(ROBOT_SYMBOLS)) == len(ROBOT_SYMBOLS)
    assert not set(ROBOT_SYMBOLS) & set(MAP_SYMBOLS)
    assert OVERFLOW_ROBOT_SYMBOL not in MAP_SYMBOLS
    assert OVERFLOW_ROBOT_SYMBOL not in ROBOT_SYMBOLS
    assert len(ROBOT_SYMBOLS) >= 60


def parse_frame(frame: str, height: int, width: int):
    lines = frame.splitlines()
    assert lines[0].startswith("step ")
    grid = lines[1 : 1 + height]
    assert len(lines) == height + 2 and all(len(row) == width for row in grid)
    return np.array([list(row) for row in grid]), lines[-1]


@pytest.mark.parametrize("steps", [0, 5])
def test_text_frame_draws_every_body_with_its_own_symbol(steps):
    # 70 robots: past the symbol set, robot_24 (once drawn `o`) and robot_42 (once `G`) included.
    env = mrpp_bench.make(
        "mrpp/Moving-16x16-16r-v0", num_robots=70, density=0.05, render_mode="ansi"
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        env.step({a: int(rng.integers(5)) for a in env.agents})
    world = env.world
    chars, legend = parse_frame(env.render(), world.height, world.width)

    def cells(symbol):
        return {tuple(cell) for cell in np.argwhere(chars == symbol).tolist()}

    robots = {tuple(world.positions[i].tolist()) for i in np.flatnonzero(world.on_grid)}
    moving = {tuple(cell) for cell in world.moving_positions.tolist()}
    assert len(moving) > 0
    waiting_goals = {tuple(world.goals[i].tolist()) for i in np.flatnonzero(~world.reached)}
    assert cells("o") == moving
    assert cells("G") == waiting_goals - robots - moving
    assert cells("#") == {tuple(c) for c in np.argwhere(world.obstacles).tolist()}
    for i in np.flatnonzero(world.on_grid).tolist():
        r, c = world.positions[i].tolist()
        want = ROBOT_SYMBOLS[i] if i < len(ROBOT_SYMBOLS) else OVERFLOW_ROBOT_SYMBOL
        assert chars[r, c] == want, f"robot_{i}"
    overflow = {tuple(world.positions[i].tolist()) for i in range(len(ROBOT_SYMBOLS), 70)}
    assert cells(OVERFLOW_ROBOT_SYMBOL) == overflow & robots
    assert legend == LEGEND
    for symbol, name in MAP_SYMBOLS.items():
        assert f"{symbol} {name}" in legend
    assert OVERFLOW_ROBOT_SYMBOL in legend


def pixel(frame, cell, dy=0, dx=0):
    """The colour at pixel (dy, dx) of a cell (0, 0 is its top-left corner, on a goal's outline)."""
    r, c = cell
    return frame[r * CELL_PX + dy, c * CELL_PX + dx].tolist()


def centre(frame, cell):
    return pixel(frame, cell, CELL_PX // 2, CELL_PX // 2)


def test_goals_are_outlined_squares_in_their_robots_colour():
    env = mrpp_bench.make(
        "mrpp/Random-16x16-16r-v0", num_robots=10, view="global", render_mode="rgb_array"
    )
    env.reset(seed=1)
    world = env.world
    frame = env.render()
    assert frame.shape == (world.height * CELL_PX, world.width * CELL_PX, 3)
    assert frame.dtype == np.uint8
    robots = {tuple(p) for p in world.positions.tolist()}
    drawn = 0
    for i, goal in enumerate(map(tuple, world.goals.tolist())):
        colour = ROBOT_PALETTE[i].tolist()
        assert pixel(frame, world.positions[i]) == colour
        assert centre(frame, world.positions[i]) == colour  # a robot fills its cell
        if goal not in robots:
            assert pixel(frame, goal) == colour  # the outline
            assert centre(frame, goal) == FREE_COLOUR.tolist()  # the inside stays free
            drawn += 1
    assert drawn >= 5


def test_walls_and_moving_obstacles_are_drawn_apart_from_robots():
    env = mrpp_bench.make("mrpp/Moving-16x16-4r-v0", render_mode="rgb_array")
    env.reset(seed=3)
    world = env.world
    frame = env.render()
    wall = tuple(np.argwhere(world.obstacles)[0])
    assert centre(frame, wall) == pixel(frame, wall) == WALL_COLOUR.tolist()
    robots = {tuple(p) for p in world.positions.tolist()}
    for cell in map(tuple, world.moving_positions.tolist()):
        if cell not in robots:
            assert centre(frame, cell) == MOVING_COLOUR.tolist()  # a disc: black inside,
            assert pixel(frame, cell) == FREE_COLOUR.tolist()  # free in the corner


def test_palette_tells_at_least_twenty_robots_apart():
    palette = ROBOT_PALETTE.astype(np.int64)
    assert len(palette) >= 150 and palette.shape[1] == 3
    assert len({tuple(c) for c in palette.tolist()}) == len(palette)
    # The first 20 colours (a 20-robot episode) are far apart in RGB, and every colour is far
    # from the wall, moving-obstacle and free colours.
    first = palette[:20]
    gaps = np.linalg.norm(first[:, None] - first[None], axis=-1)
    assert gaps[~np.eye(20, dtype=bool)].min() > 50
    for other in (FREE_COLOUR, WALL_COLOUR, MOVING_COLOUR):
        assert np.linalg.norm(palette - other.astype(np.int64), axis=1).min() > 75


def test_twenty_robots_get_twenty_colours_in_the_frame():
    env = mrpp_bench.make("mrpp/Random-32x32-16r-v0", num_robots=20, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    colours = {tuple(centre(frame, cell)) for cell in env.world.positions.tolist()}
    assert len(colours) == 20


def test_shared_goal_is_outlined_in_the_first_robot_on_its_way():
    env = mrpp_bench.make("mrpp/PaperOpen-v0", render_mode="rgb_array")
    env.reset(seed=0)
    goal = (0, env.world.width - 1)
    assert pixel(env.render(), goal) == ROBOT_PALETTE[0].tolist()
    # robot_0 gone from the way: the goal takes robot_1's colour.
    env.world.reached[0] = True
    assert pixel(env.render(), goal) == ROBOT_PALETTE[1].tolist()


def test_paint_frame_refuses_cells_too_small_for_an_outline():
    with pytest.raises(ValueError, match="at least 4"):
        paint_frame(np.zeros((2, 2), bool), np.zeros((0, 2)), [], [], [], [], cell_px=2)
