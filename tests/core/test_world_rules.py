"""Golden ASCII-map cases for the step rules (docs/rules.md, "One step", steps 3 to 6)."""

from __future__ import annotations

import numpy as np
import pytest

from mrpp_bench.core.world import COLLISION_KINDS, initial_headings, relative_to_direction
from tests.worlds import (
    DOWN,
    LEFT,
    RIGHT,
    STAY,
    UP,
    dedent,
    picture_of,
    random_instance,
    world_from_arrays,
    world_from_picture,
)

FAR = (0, 0)  # a goal nobody reaches in these cases


def step(world, moves):
    outcome = world.step(np.array(moves, dtype=np.int64))
    kinds = [COLLISION_KINDS[k] for k in outcome.collision]
    return outcome, kinds


def test_vertex_conflict_both_stay():
    world = world_from_picture("#.....\n#0.1..", {0: FAR, 1: FAR})
    _, kinds = step(world, [RIGHT, LEFT])
    assert picture_of(world) == dedent("#.....\n#0.1..")
    assert kinds == ["robot", "robot"]


def test_swap_is_forbidden():
    world = world_from_picture("#.....\n#.01..", {0: FAR, 1: FAR})
    _, kinds = step(world, [RIGHT, LEFT])
    assert picture_of(world) == dedent("#.....\n#.01..")
    assert kinds == ["robot", "robot"]


def test_following_moves_the_whole_chain():
    world = world_from_picture("#.....\n#.01..", {0: FAR, 1: FAR})
    _, kinds = step(world, [RIGHT, RIGHT])
    assert picture_of(world) == dedent("#.....\n#..01.")
    assert kinds == [None, None]


def test_following_into_a_robot_that_stays_is_a_collision():
    world = world_from_picture("#....\n#.012", {0: FAR, 1: FAR, 2: FAR})
    _, kinds = step(world, [RIGHT, RIGHT, RIGHT])
    # robot_2 hits the map edge, and the chain behind it stops.
    assert picture_of(world) == dedent("#....\n#.012")
    assert kinds == ["robot", "robot", "wall"]


def test_rotation_of_three_robots_around_a_free_cell():
    world = world_from_picture(
        """
        #....
        #01..
        #.2..
        """,
        {0: FAR, 1: FAR, 2: FAR},
    )
    # 2 moves left into the free cell, 1 down into 2's old cell, 0 right into 1's old cell.
    _, kinds = step(world, [RIGHT, DOWN, LEFT])
    assert picture_of(world) == dedent(
        """
        #....
        #.0..
        #21..
        """
    )
    assert kinds == [None, None, None]


def test_rotation_of_four_robots_in_a_full_cycle():
    world = world_from_picture(
        """
        #.....
        #.01..
        #.32..
        """,
        {i: FAR for i in range(4)},
    )
    _, kinds = step(world, [RIGHT, DOWN, LEFT, UP])
    assert picture_of(world) == dedent(
        """
        #.....
        #.30..
        #.21..
        """
    )
    assert kinds == [None] * 4


def test_robot_waiting_blocks_a_mover():
    world = world_from_picture("#.01.", {0: FAR, 1: FAR})
    _, kinds = step(world, [RIGHT, STAY])
    assert picture_of(world) == dedent("#.01.")
    assert kinds == ["robot", None]


def test_wall_and_map_edge_block():
    world = world_from_picture(".#0\n...", {0: (1, 0)})
    _, kinds = step(world, [LEFT])
    assert kinds == ["wall"]
    _, kinds = step(world, [UP])
    assert kinds == ["wall"]
    assert picture_of(world) == dedent(".#0\n...")


def test_moving_obstacle_swap_blocks_both():
    # The obstacle bounces left into the robot's cell while the robot moves right into it.
    world = world_from_picture("#....\n#.0o.", {0: FAR}, moving_dirs=(LEFT,))
    _, kinds = step(world, [RIGHT])
    assert kinds == ["obstacle"]
    # Step 5: the obstacle's next cell holds the robot, so it stays and reverses.
    assert picture_of(world) == dedent("#....\n#.0o.")
    assert world.moving_dirs[0] == RIGHT
    step(world, [STAY])
    assert picture_of(world) == dedent("#....\n#.0.o")


def test_robot_cannot_enter_a_moving_obstacles_next_cell():
    world = world_from_picture("#.....\n#0.o..", {0: FAR}, moving_dirs=(LEFT,))
    _, kinds = step(world, [RIGHT])
    assert kinds == ["obstacle"]
    assert picture_of(world) == dedent("#.....\n#0o...")


def test_bounce_reverses_at_walls():
    world = world_from_picture("#0...\n#..o#", {0: FAR}, moving_dirs=(RIGHT,))
    step(world, [STAY])
    assert picture_of(world) == dedent("#0...\n#.o.#")
    assert world.moving_dirs[0] == LEFT


def test_shared_goal_remove_lets_the_next_robot_in():
    world = world_from_picture("#.10.", {0: (0, 4), 1: (0, 4)}, on_goal="remove")
    outcome, kinds = step(world, [RIGHT, RIGHT])
    assert kinds == [None, None]
    assert outcome.reached.tolist() == [True, False]
    assert picture_of(world) == dedent("#..1.")
    outcome, kinds = step(world, [STAY, RIGHT])
    assert outcome.reached.tolist() == [False, True]
    assert picture_of(world) == dedent("#....")
    assert world.steps.tolist() == [1, 2]


def test_on_goal_stay_leaves_an_obstacle():
    world = world_from_picture("#.10.", {0: (0, 3), 1: (0, 4)}, on_goal="stay")
    outcome, _ = step(world, [STAY, RIGHT])
    assert outcome.reached.tolist() == [True, False]
    assert world.live.tolist() == [False, True]
    _, kinds = step(world, [STAY, RIGHT])
    # robot_0 is done but still on the grid: robot_1 collides with it.
    assert kinds == [None, "robot"]
    assert picture_of(world) == dedent("#.10.")


def test_collision_terminate_ends_the_robot():
    world = world_from_picture("#0#..", {0: (0, 4)}, collision="terminate")
    outcome, kinds = step(world, [RIGHT])
    assert kinds == ["wall"]
    assert world.live.tolist() == [False]
    assert not outcome.reached[0]


def test_initial_heading_and_relative_turns():
    starts = np.array([[5, 0], [5, 0], [5, 5], [0, 0]])
    goals = np.array([[0, 9], [0, 2], [9, 5], [0, 3]])
    headings = initial_headings(starts, goals)
    assert headings.tolist() == [RIGHT, UP, DOWN, RIGHT]
    dirs = relative_to_direction(np.array([0, 1, 2, 3, 4]), np.full(5, UP))
    assert dirs.tolist() == [UP, LEFT, RIGHT, DOWN, STAY]


def test_non_square_world_keeps_axes_apart():
    world = world_from_picture(
        """
        ........
        .0......
        ........
        """,
        {0: (2, 7)},
    )
    for move in [DOWN] * 3 + [RIGHT] * 6:
        step(world, [move])
    # Row index is bounded by 3 rows, column by 8 columns: the robot ends at the goal.
    assert world.reached[0]
    assert world.positions[0].tolist() == [2, 7]


@pytest.mark.parametrize("model", ["bounce", "random_walk"])
def test_moving_obstacles_never_overlap(model):
    world = world_from_picture(
        """
        #o.o..
        ..o...
        .o..o.
        ......
        """,
        {},
        moving_dirs=(RIGHT, LEFT, DOWN, UP, LEFT),
        moving_model=model,
        seed=3,
    )
    for _ in range(50):
        world.step(np.zeros(0, dtype=np.int64))
        cells = {tuple(c) for c in world.moving_positions.tolist()}
        assert len(cells) == len(world.moving_positions)
        assert not world.obstacles[world.moving_positions[:, 0], world.moving_positions[:, 1]].any()


def test_vertical_swap_is_forbidden():
    world = world_from_picture(
        """
        #...
        .0..
        .1..
        ....
        """,
        {0: FAR, 1: FAR},
    )
    _, kinds = step(world, [DOWN, UP])
    assert picture_of(world) == dedent("#...\n.0..\n.1..\n....")
    assert kinds == ["robot", "robot"]
    # The same two robots moving the same way go through (so only the swap is stopped).
    _, kinds = step(world, [DOWN, DOWN])
    assert picture_of(world) == dedent("#...\n....\n.0..\n.1..")
    assert kinds == [None, None]


def test_vertical_vertex_conflict_both_stay():
    world = world_from_picture("..0\n...\n..1", {0: FAR, 1: FAR})
    _, kinds = step(world, [DOWN, UP])
    assert picture_of(world) == dedent("..0\n...\n..1")
    assert kinds == ["robot", "robot"]


def test_heading_turns_to_a_move_blocked_by_a_wall_or_the_map_edge():
    # robot_0 in the top-left corner with a wall to its right; its goal below makes it face down.
    world = world_from_picture("0#...\n.....", {0: (1, 0)})
    assert world.headings.tolist() == [DOWN]
    for move in (RIGHT, UP, LEFT):  # wall, top edge, left edge
        before = world.headings[0]
        _, kinds = step(world, [move])
        assert kinds == ["wall"]
        assert world.positions[0].tolist() == [0, 0]
        assert world.headings[0] == move != before
    _, kinds = step(world, [STAY])
    assert world.headings.tolist() == [LEFT], "staying keeps the heading"


def test_heading_turns_to_a_move_blocked_by_a_robot_or_an_obstacle():
    world = world_from_picture("1.o\n0..", {0: (1, 2), 1: (1, 0)}, moving_dirs=(LEFT,))
    assert world.headings.tolist() == [RIGHT, DOWN]
    _, kinds = step(world, [UP, RIGHT])  # robot_0 into robot_1; robot_1 into the obstacle's path
    assert kinds == ["robot", "obstacle"]
    assert world.headings.tolist() == [UP, RIGHT]


def test_initial_heading_ties_go_vertical():
    starts = np.full((4, 2), 5)
    goals = np.array([[2, 8], [8, 2], [2, 2], [8, 8]])  # |d_row| == |d_col| for each
    assert initial_headings(starts, goals).tolist() == [UP, DOWN, UP, DOWN]
    # One step off the tie, the larger axis wins.
    assert initial_headings(starts[:2], np.array([[2, 9], [8, 1]])).tolist() == [RIGHT, LEFT]
    # The world starts with these headings.
    world = world_from_picture(".....\n.....\n..0..\n.1...", {0: (0, 4), 1: (1, 0)})
    assert world.headings.tolist() == [UP, UP]


def test_step_takes_any_integer_moves():
    """A list or an int32 array of moves steps like the int64 array the kernel wants."""
    pictures = [world_from_picture("#.....\n#0.1..", {0: FAR, 1: FAR}) for _ in range(3)]
    for world, moves in zip(
        pictures,
        ([RIGHT, RIGHT], np.array([RIGHT, RIGHT], dtype=np.int32), np.array([RIGHT, RIGHT])),
        strict=True,
    ):
        world.step(moves)
    assert picture_of(pictures[0]) == picture_of(pictures[1]) == picture_of(pictures[2])
    assert picture_of(pictures[0]) == dedent("#.....\n#.0.1.")


@pytest.mark.parametrize("on_goal", ["remove", "stay", "nothing", "next"])
def test_goals_reached_counts_every_arrival_under_every_on_goal_rule(on_goal):
    """``goals_reached`` against a plain count: an arrival is a step that ends on the goal the
    robot held before it, from another cell. Random moves on a small open map, many seeds."""
    total = 0
    for seed in range(30):
        obstacles, starts, goals, _ = random_instance(seed, 3, 3, 4, 0.0)
        world = world_from_arrays(obstacles, starts, goals, seed=seed, on_goal=on_goal)
        rng = np.random.default_rng(seed)
        expected = np.zeros(3, dtype=np.int64)
        for _ in range(40):
            if not world.live.any():
                break
            before_cells, before_goals = world.positions.copy(), world.goals.copy()
            world.step(rng.integers(-1, 4, size=3))
            for i in range(3):
                on = tuple(world.positions[i]) == tuple(before_goals[i])
                expected[i] += on and tuple(before_cells[i]) != tuple(before_goals[i])
        assert world.goals_reached.tolist() == expected.tolist(), seed
        total += int(expected.sum())
    assert total >= 30  # arrivals happened (several per episode under "next" and "nothing")
