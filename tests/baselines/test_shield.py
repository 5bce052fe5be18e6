"""The PIBT collision shield: collision free among robots, the robots' own choices where those
already were, PIBT's priorities and pushes, and the cells it never enters."""

from __future__ import annotations

import copy

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.baselines.base import move_to_action
from mrpp_bench.baselines.shield import PIBTShield
from mrpp_bench.core.world import STAY, relative_to_direction
from tests.worlds import random_instance, world_from_arrays, world_from_picture

ROBOT = 3  # COLLISION_KINDS index of a robot collision
OBSTACLE = 2
WAIT = {"absolute": 0, "relative": 4}


def _directions(world, actions: np.ndarray, action_set: str) -> np.ndarray:
    if action_set == "relative":
        return relative_to_direction(actions, world.headings)
    return np.where(actions == 0, STAY, actions - 1)


def _random_world(
    seed, robots, height, width, density, action_set, on_goal, movers, model="random_walk"
):
    instance = random_instance(seed, robots, height, width, density, spare=movers)
    if instance is None:
        return None
    obstacles, starts, goals, spare = instance
    return world_from_arrays(
        obstacles,
        starts,
        goals,
        moving_cells=spare,
        seed=seed,
        action_set=action_set,
        on_goal=on_goal,
        moving_model=model,
        moving_dirs=tuple(np.random.default_rng(seed).integers(0, 4, movers).tolist()),
    )


worlds = st.tuples(
    st.integers(0, 10_000),
    st.integers(2, 12),
    st.integers(3, 8),
    st.integers(3, 9),
    st.sampled_from([0.0, 0.15, 0.3]),
    st.sampled_from(["absolute", "relative"]),
    st.sampled_from(["remove", "stay"]),
)


@settings(max_examples=80, deadline=None)
@given(worlds, st.integers(0, 3), st.sampled_from(["random_walk", "bounce"]))
def test_shielded_actions_never_collide_with_robots_or_moving_obstacles(args, movers, model):
    world = _random_world(*args, movers, model)
    if world is None:
        return
    action_set = args[5]
    shield = PIBTShield(world, action_set == "relative")
    rng = np.random.default_rng(args[0])
    for _ in range(25):
        if not world.live.any():
            break
        actions = shield.actions(rng.normal(size=(world.num_robots, 5)))
        outcome = world.step(_directions(world, actions, action_set))
        kinds = outcome.collision[outcome.active]
        assert not (kinds == ROBOT).any() and not (kinds == OBSTACLE).any()


@settings(max_examples=80, deadline=None)
@given(worlds)
def test_the_shield_keeps_choices_that_already_avoid_each_other(args):
    """Without moving obstacles, greedy actions that collide with no robot come back as they
    are (waits, bumps into walls, chains and rotations included)."""
    world = _random_world(*args, 0)
    if world is None:
        return
    action_set = args[5]
    rng = np.random.default_rng(args[0] + 1)
    for _ in range(20):
        scores = rng.normal(size=(world.num_robots, 5))
        greedy = scores.argmax(axis=1)
        trial = copy.deepcopy(world)
        outcome = trial.step(_directions(trial, greedy, action_set))
        if (outcome.collision[outcome.active] == ROBOT).any():
            continue
        got = PIBTShield(world, action_set == "relative").actions(scores)
        assert (got[world.live] == greedy[world.live]).all()


def _scores(preferences: dict[int, list[int]], n: int) -> np.ndarray:
    """Scores that rank each robot's actions in the given order (unlisted ones last)."""
    scores = np.zeros((n, 5))
    for robot, order in preferences.items():
        for rank, action in enumerate(order):
            scores[robot, action] = 10.0 - rank
    return scores


# Absolute actions: 0 stay, 1 up, 2 down, 3 left, 4 right.
STAY_A, UP_A, DOWN_A, LEFT_A, RIGHT_A = 0, 1, 2, 3, 4


def test_of_two_robots_wanting_one_cell_the_higher_priority_goes():
    # Robot 0 is 4 steps from its goal, robot 1 two: robot 0 starts with the higher priority.
    world = world_from_picture("0.1..", {0: (0, 4), 1: (0, 0)})
    shield = PIBTShield(world, relative=False)
    both_want_the_middle = _scores({0: [RIGHT_A, STAY_A], 1: [LEFT_A, STAY_A, RIGHT_A]}, 2)
    assert shield.actions(both_want_the_middle).tolist() == [RIGHT_A, STAY_A]
    world.step(_directions(world, np.array([RIGHT_A, STAY_A]), "absolute"))
    # Now robot 0 wants robot 1's cell and robot 1 robot 0's (a swap): robot 0 goes first and
    # pushes robot 1 to its next choice that is free, to the right.
    swap = _scores({0: [RIGHT_A, STAY_A], 1: [LEFT_A, STAY_A, RIGHT_A]}, 2)
    assert shield.actions(swap).tolist() == [RIGHT_A, RIGHT_A]


def test_priorities_follow_pibts_rule_and_order_the_robots():
    # Robot 0 lands on its goal (its priority drops to its fraction), robot 1 does not (+1).
    world = world_from_picture("0.1..", {0: (0, 1), 1: (0, 4)})
    shield = PIBTShield(world, relative=False)
    start = shield._prio.copy()
    shield.actions(_scores({0: [RIGHT_A], 1: [RIGHT_A]}, 2))
    assert shield._prio[0] == start[0] and shield._prio[1] == start[1] + 1.0
    # The higher priority takes the cell both want, whichever robot it is.
    world = world_from_picture("0.1..", {0: (0, 4), 1: (0, 0)})
    both_want_the_middle = _scores({0: [RIGHT_A, STAY_A], 1: [LEFT_A, STAY_A]}, 2)
    for prio, want in (([0.1, 5.0], [STAY_A, LEFT_A]), ([5.0, 0.1], [RIGHT_A, STAY_A])):
        shield = PIBTShield(world, relative=False)
        shield._prio[:] = prio
        assert shield.actions(both_want_the_middle).tolist() == want


def test_the_cells_of_robots_that_stay_for_good_are_never_entered():
    world = world_from_picture(
        """
        01.
        ...
        """,
        {0: (1, 2), 1: (0, 1)},
        on_goal="stay",
    )
    world.live[1] = False  # robot 1 finished on its goal and stays there as an obstacle
    shield = PIBTShield(world, relative=False)
    into_it = _scores({0: [RIGHT_A, DOWN_A, STAY_A]}, 2)
    assert shield.actions(into_it)[0] == DOWN_A


def test_cells_a_moving_obstacle_may_enter_next_are_never_entered():
    world = world_from_picture("0..o.", {0: (0, 4)}, moving_dirs=(2,))
    shield = PIBTShield(world, relative=False)
    assert shield.actions(_scores({0: [RIGHT_A, STAY_A]}, 1))[0] == RIGHT_A  # (0, 1) is safe
    world.positions[0] = (0, 1)  # next to the obstacle's reach: (0, 2) is not
    world.robot_grid[0, 0], world.robot_grid[0, 1] = -1, 0
    assert shield.actions(_scores({0: [RIGHT_A, LEFT_A, STAY_A]}, 1))[0] == LEFT_A


def test_a_bouncing_obstacle_blocks_only_the_cell_it_enters_next():
    # The obstacle at (0, 3) heads left, into (0, 2): (0, 4) behind it stays open to a robot
    # under "bounce"; under "random_walk" it may go there, so the robot waits.
    picture = """
        ...o.
        ....0
        """
    for model, want in (("bounce", UP_A), ("random_walk", STAY_A)):
        world = world_from_picture(picture, {0: (0, 4)}, moving_dirs=(2,), moving_model=model)
        shield = PIBTShield(world, relative=False)
        assert shield.actions(_scores({0: [UP_A, LEFT_A, STAY_A]}, 1))[0] == want, model


def test_a_robot_kept_in_place_waits_unless_a_bump_was_its_own_choice():
    # A bump into a wall leaves a robot in place (and turns it, with relative actions). The
    # shield keeps a bump the network chose first, and never makes one it did not choose: a
    # robot kept from its move waits (a bump is a wall collision, the end of the episode under
    # collision="terminate").
    picture = """
        #..
        0.o
        """
    for relative, wait in ((False, STAY_A), (True, 4)):
        world = world_from_picture(picture, {0: (0, 2)}, moving_model="random_walk")
        shield = PIBTShield(world, relative=relative)
        action_set = "relative" if relative else "absolute"
        heading = int(world.headings[0])
        up = move_to_action((1, 0), (0, 0), heading, action_set)
        right = move_to_action((1, 0), (1, 1), heading, action_set)
        # Right is next to the randomly walking obstacle, up is a wall.
        assert shield.actions(_scores({0: [right, up, wait]}, 1))[0] == wait
        assert shield.actions(_scores({0: [up, right, wait]}, 1))[0] == up


def test_cells_are_free_again_once_the_obstacle_has_gone():
    # One shield over several steps: the cells it blocked for an obstacle are not kept.
    world = world_from_picture(
        """
        0.o...
        ......
        """,
        {0: (0, 5)},
        moving_dirs=(3,),
    )
    shield = PIBTShield(world, relative=False)
    wants_right = _scores({0: [RIGHT_A, STAY_A]}, 1)
    assert shield.actions(wants_right)[0] == RIGHT_A  # (0, 1): the obstacle goes to (0, 3)
    world.step(np.array([STAY]))  # the obstacle moves on to (0, 3), the robot waits
    world.step(np.array([STAY]))  # (0, 4)
    assert tuple(world.moving_positions[0]) == (0, 4)
    world.positions[0] = (0, 2)  # the robot where the obstacle was
    world.robot_grid[0, 0], world.robot_grid[0, 2] = -1, 0
    assert shield.actions(wants_right)[0] == RIGHT_A  # (0, 3), which it held two steps ago


def test_a_bouncing_obstacle_that_must_turn_back_blocks_the_cell_behind_it():
    # Facing a wall, the obstacle at (0, 2) turns back into (0, 1): the robot may not go there.
    world = world_from_picture("0.o#", {0: (0, 1)}, moving_dirs=(3,))
    shield = PIBTShield(world, relative=False)
    assert shield.actions(_scores({0: [RIGHT_A, STAY_A]}, 1))[0] == STAY_A


def test_obstacles_pick_their_next_cells_in_index_order():
    # Obstacle 0 at (0, 0) takes (0, 1); obstacle 1 at (0, 2), also heading there, finds it
    # picked and turns back into (0, 3), which the robot below it may then not enter.
    world = world_from_picture(
        """
        o.o.
        ...0
        """,
        {0: (0, 3)},
        moving_dirs=(3, 2),
    )
    shield = PIBTShield(world, relative=False)
    assert shield.actions(_scores({0: [UP_A, STAY_A]}, 1))[0] == STAY_A
    trial = copy.deepcopy(world)
    trial.step(np.array([STAY]))
    assert tuple(trial.moving_positions[1]) == (0, 3)  # as the rules have it


def test_scores_of_the_wrong_shape_are_refused():
    world = world_from_picture("0.", {0: (0, 1)})
    shield = PIBTShield(world, relative=False)
    try:
        shield.actions(np.zeros((2, 5)))
    except ValueError as err:
        assert "one row of 5 per robot" in str(err)
    else:
        raise AssertionError("a (2, 5) score table for one robot was accepted")


def test_a_robot_that_reaches_its_goal_drops_back_to_its_fraction():
    # Both priorities were accumulated off the goals: robot 0 steps onto its goal and keeps only
    # the fraction, robot 1 does not and grows by one (PIBT's rule, recomputed here).
    world = world_from_picture("0.1..", {0: (0, 1), 1: (0, 4)})
    shield = PIBTShield(world, relative=False)
    shield._prio[:] = [3.25, 2.5]
    shield.actions(_scores({0: [RIGHT_A], 1: [RIGHT_A]}, 2))
    assert shield._prio.tolist() == [0.25, 3.5]


def test_the_cells_of_robots_that_have_left_the_grid_are_free():
    # Under on_goal="remove" robot 1 leaves the grid on reaching (0, 2); robot 0, behind it,
    # may then step into that cell.
    world = world_from_picture("01..", {0: (0, 3), 1: (0, 2)}, on_goal="remove")
    world.step(_directions(world, np.array([RIGHT_A, RIGHT_A]), "absolute"))
    assert not world.on_grid[1] and tuple(world.positions[1]) == (0, 2)
    assert tuple(world.positions[0]) == (0, 1)
    shield = PIBTShield(world, relative=False)
    assert shield.actions(_scores({0: [RIGHT_A, STAY_A]}, 2))[0] == RIGHT_A
