"""Golden cases for the observation channels (docs/rules.md#observations) on non-square maps."""

from __future__ import annotations

import numpy as np
import pytest

from mrpp_bench.core.observation import CHANNELS, ObservationBuilder
from mrpp_bench.core.world import DIRECTIONS
from tests.worlds import DOWN, LEFT, RIGHT, STAY, UP, world_from_picture

# 4 rows x 7 columns: walls, two moving obstacles, three robots.
PICTURE = """
.......
.0.o.#.
..#..1.
o...2..
"""
GOALS = {0: (3, 6), 1: (0, 0), 2: (0, 6)}


def cells(text: str) -> np.ndarray:
    """A golden channel: `x` (or `#`) marks a 1, `.` a 0."""
    rows = [line.strip() for line in text.strip().splitlines()]
    return np.array([[ch in "x#" for ch in row] for row in rows], dtype=np.float32)


def channel(obs: np.ndarray, name: str) -> np.ndarray:
    return obs[CHANNELS.index(name)]


def global_obs(world, robots, with_ahead=False):
    return ObservationBuilder("global", 1, with_ahead).build(world, np.array(robots))


def test_global_channels_with_moving_obstacles_are_exact():
    world = world_from_picture(PICTURE, GOALS, moving_dirs=(RIGHT, UP))
    obs = global_obs(world, [0, 1, 2])
    assert obs.shape == (3, 5, 4, 7)
    static = cells(
        """
        .......
        .....x.
        ..x....
        .......
        """
    )
    moving = cells(
        """
        .......
        ...x...
        .......
        x......
        """
    )
    for o in obs:
        assert np.array_equal(channel(o, "static_obstacles"), static)
        assert np.array_equal(channel(o, "moving_obstacles"), moving)
    others_of_0 = cells(
        """
        .......
        .......
        .....x.
        ....x..
        """
    )
    others_of_2 = cells(
        """
        .......
        .x.....
        .....x.
        .......
        """
    )
    assert np.array_equal(channel(obs[0], "other_robots"), others_of_0)
    assert np.array_equal(channel(obs[2], "other_robots"), others_of_2)
    # After a step the obstacles have moved (bounce: right, up) and the channel follows them.
    world.step(np.array([STAY, STAY, STAY]))
    obs = global_obs(world, [0])
    moved = cells(
        """
        .......
        ....x..
        x......
        .......
        """
    )
    assert np.array_equal(channel(obs[0], "moving_obstacles"), moved)
    assert np.array_equal(channel(obs[0], "other_robots"), others_of_0)


def test_goal_and_self_channels_on_a_non_square_global_view():
    world = world_from_picture(PICTURE, GOALS, moving_dirs=(RIGHT, UP))
    obs = global_obs(world, [0, 1, 2])
    for k, i in enumerate([0, 1, 2]):
        goal = np.zeros((4, 7), dtype=np.float32)
        goal[GOALS[i]] = 1
        assert np.array_equal(channel(obs[k], "goal"), goal), f"robot_{i}"
        me = np.zeros((4, 7), dtype=np.float32)
        me[tuple(world.positions[i])] = 1
        assert np.array_equal(channel(obs[k], "self"), me)
    # (3, 6) is the last row and column of the 4 x 7 map: no clipping to a square.
    assert np.argwhere(channel(obs[0], "goal")).tolist() == [[3, 6]]


@pytest.mark.parametrize("heading", [UP, DOWN, LEFT, RIGHT])
@pytest.mark.parametrize("view", ["global", "local"])
def test_cell_ahead_is_the_cell_in_the_heading(heading, view):
    world = world_from_picture(PICTURE, GOALS, moving_dirs=(RIGHT, UP))
    world.headings[:] = heading
    obs = ObservationBuilder(view, 2, True).build(world, np.array([0, 1]))
    dr, dc = DIRECTIONS[heading].tolist()
    for k, i in enumerate([0, 1]):
        r, c = world.positions[i].tolist()
        centre = (r, c) if view == "global" else (2, 2)
        ahead = channel(obs[k], "ahead")
        assert np.argwhere(ahead).tolist() == [[centre[0] + dr, centre[1] + dc]]


def test_local_view_in_the_last_row_and_column():
    # robot_0 in the bottom-right corner, radius 2: the crop's last two rows and columns are
    # outside the map and read as static obstacles, and nothing else.
    world = world_from_picture(
        """
        ......
        ...#..
        ...o1.
        .#..#0
        """,
        {0: (0, 0), 1: (0, 5)},
        moving_dirs=(UP,),
    )
    obs = ObservationBuilder("local", 2, True).build(world, np.array([0]))[0]
    assert obs.shape == (6, 5, 5)
    golden = {
        "static_obstacles": """
            x..xx
            ...xx
            .x.xx
            xxxxx
            xxxxx
            """,
        "moving_obstacles": """
            .....
            x....
            .....
            .....
            .....
            """,
        "other_robots": """
            .....
            .x...
            .....
            .....
            .....
            """,
        "self": """
            .....
            .....
            ..x..
            .....
            .....
            """,
        # The goal (0, 0) is outside the crop: drawn on the nearest border cell.
        "goal": """
            x....
            .....
            .....
            .....
            .....
            """,
        # Facing left (the goal is further along the columns).
        "ahead": """
            .....
            .....
            .x...
            .....
            .....
            """,
    }
    for name, text in golden.items():
        assert np.array_equal(channel(obs, name), cells(text)), name


@pytest.mark.parametrize("on_goal", ["stay", "remove"])
def test_finished_robots_are_other_robots_only_when_they_stay(on_goal):
    world = world_from_picture("0.1..\n.....", {0: (0, 1), 1: (1, 4)}, on_goal=on_goal)
    world.step(np.array([RIGHT, STAY]))
    assert world.reached.tolist() == [True, False]
    seen = channel(global_obs(world, [1])[0], "other_robots")
    expected = np.zeros((2, 5), dtype=np.float32)
    if on_goal == "stay":
        expected[0, 1] = 1
    assert np.array_equal(seen, expected)
