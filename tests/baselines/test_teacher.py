"""The teachers (``cost_to_go``, ``pibt_state``): their rules on golden maps; the batched labels
against the policies."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import mrpp_bench
from mrpp_bench.baselines.teacher import (
    CostToGoPolicy,
    CostToGoTeacher,
    PIBTStatePolicy,
    PIBTStateTeacher,
)
from mrpp_bench.core import load_ascii_map
from mrpp_bench.core.search import bfs_distances
from mrpp_bench.core.world import STAY

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def teacher_moves(
    ascii_map, robots, goals, moving=(), live=None, finished=(), teacher=CostToGoTeacher
):
    """The teacher's directions on one world: ``robots`` and ``goals`` are (row, col) lists in
    index order; ``finished`` robots stay on the grid, not live."""
    grid = load_ascii_map(ascii_map).obstacles
    n = len(robots)
    robot_grid = np.full(grid.shape, -1, dtype=np.int64)
    for k, (r, c) in enumerate(robots):
        robot_grid[r, c] = k
    moving_grid = np.zeros(grid.shape, dtype=bool)
    for r, c in moving:
        moving_grid[r, c] = True
    live = np.array([k not in finished for k in range(n)]) if live is None else np.array(live)

    class Map:  # the one thing the teacher asks of a World
        def distances_to(self, goal):
            return bfs_distances(grid, tuple(goal))

    return (
        teacher()
        .directions(
            [Map()],
            grid[None],
            moving_grid[None],
            robot_grid[None],
            np.array(robots, dtype=np.int64)[None],
            np.array(goals, dtype=np.int64)[None],
            live[None],
        )[0]
        .tolist()
    )


def test_a_robot_follows_an_earlier_one_out_of_a_cell_but_not_a_later_one():
    corridor = "......"
    # robot_0 leads: robot_1 may enter the cell robot_0 leaves this step.
    assert teacher_moves(corridor, [(0, 2), (0, 1)], [(0, 5), (0, 5)]) == [RIGHT, RIGHT]
    # robot_1 leads: robot_0 decides first and does not know robot_1 leaves, so it waits.
    assert teacher_moves(corridor, [(0, 1), (0, 2)], [(0, 5), (0, 5)]) == [STAY, RIGHT]


def test_no_swap_and_no_two_robots_into_one_cell():
    # Head-on in a corridor: robot_0 cannot enter robot_1's cell (it has not decided), robot_1
    # would swap with robot_0, which stays: both wait (the teacher has no recovery).
    assert teacher_moves("....", [(0, 1), (0, 2)], [(0, 3), (0, 0)]) == [STAY, STAY]
    # Two robots wanting the same free cell: the earlier one takes it.
    assert teacher_moves("...", [(0, 0), (0, 2)], [(0, 1), (0, 1)]) == [RIGHT, STAY]


def test_a_second_shortest_direction_is_taken_when_the_first_is_held():
    open_map = """
        ...
        ...
    """
    # Down and right both lead to (1, 1) in two steps; down's cell is a finished robot's.
    assert teacher_moves(open_map, [(0, 0), (1, 0)], [(1, 1), (1, 0)], finished=(1,)) == [
        RIGHT,
        STAY,
    ]


def test_moving_obstacles_and_their_next_cells_are_not_entered():
    corridor = "......"
    # The obstacle at (0, 4) may step into (0, 3): the robot at (0, 2) waits.
    assert teacher_moves(corridor, [(0, 2)], [(0, 5)], moving=[(0, 4)]) == [STAY]
    assert teacher_moves(corridor, [(0, 1)], [(0, 5)], moving=[(0, 4)]) == [RIGHT]


def test_robots_on_their_goal_or_cut_off_wait():
    assert teacher_moves("..#.", [(0, 3), (0, 0)], [(0, 3), (0, 3)]) == [STAY, STAY]


def pibt_moves(*args, **kwargs):
    return teacher_moves(*args, teacher=PIBTStateTeacher, **kwargs)


def test_pibt_state_pushes_the_later_robot_aside_where_cost_to_go_deadlocks():
    # Head-on in a corridor: cost_to_go waits for ever; the robot further left goes first and
    # the other is pushed back, away from its own goal (it may not swap); the first waits for
    # the cell to be free (no following).
    robots, goals = [(0, 1), (0, 2)], [(0, 3), (0, 0)]
    assert teacher_moves("....", robots, goals) == [STAY, STAY]
    assert pibt_moves("....", robots, goals) == [STAY, RIGHT]
    # The order is the cells', not the indices': with the indices swapped, the same robot
    # (the one on the right) yields.
    assert pibt_moves("....", robots[::-1], goals[::-1]) == [RIGHT, STAY]
    # Row-major: the robot above goes first.
    assert pibt_moves(".\n.\n.\n.", [(2, 0), (1, 0)], [(0, 0), (3, 0)]) == [DOWN, STAY]


def test_pibt_state_never_enters_a_held_cell_so_a_train_moves_from_its_head():
    robots, goals = [(0, 0), (0, 1), (0, 2)], [(0, 3), (0, 4), (0, 5)]
    assert pibt_moves("......", robots, goals) == [STAY, STAY, RIGHT]
    assert pibt_moves("......", robots[::-1], goals[::-1]) == [RIGHT, STAY, STAY]


def test_pibt_state_waits_where_no_one_can_give_way_and_never_swaps():
    assert pibt_moves("..", [(0, 0), (0, 1)], [(0, 1), (0, 0)]) == [STAY, STAY]


def test_pibt_state_keeps_out_of_moving_obstacles_reach_and_parked_robots():
    # Of the two shortest steps, right is next to a moving obstacle: down is taken; with the
    # obstacle diagonally next to the robot, both are out and the robot waits.
    assert pibt_moves("....\n....", [(0, 0)], [(1, 3)], moving=[(0, 2)]) == [DOWN]
    assert pibt_moves("....\n....", [(0, 0)], [(1, 3)], moving=[(1, 1)]) == [STAY]
    # A finished robot on its goal (on_goal="stay") is a wall: robot 0 cannot push it.
    assert pibt_moves("...", [(0, 0), (0, 1)], [(0, 2), (0, 1)], finished=(1,)) == [STAY, STAY]


@pytest.mark.parametrize("policy", [CostToGoPolicy, PIBTStatePolicy])
@pytest.mark.parametrize(
    ("env_id", "overrides"),
    [
        ("mrpp/PaperDynamic-v0", {}),
        ("mrpp/Moving-16x16-4r-v0", {"on_goal": "stay", "num_robots": 8, "max_steps": 48}),
        ("mrpp/LifelongRandom-32x32-16r-v0", {"max_steps": 48}),
    ],
)
def test_the_teacher_never_collides(env_id, overrides, policy):
    from mrpp_bench.rollout import run_episode

    env = mrpp_bench.make(env_id, **overrides)
    moved = 0
    for seed in range(3):
        result = run_episode(env, policy(), seed)
        assert sum(sum(robot.collisions.values()) for robot in result.trace.robots.values()) == 0
        moved += sum(len(set(robot.cells)) for robot in result.trace.robots.values())
    assert moved > 30


@pytest.mark.parametrize(
    ("expert", "policy_class"),
    [("cost_to_go", CostToGoPolicy), ("pibt_state", PIBTStatePolicy)],
)
@pytest.mark.parametrize(
    ("env_id", "overrides"),
    [
        # Moving obstacles, relative actions, removal; episodes short enough that worlds start
        # new ones on new maps with the same (shared) goal.
        ("mrpp/PaperDynamic-v0", {"max_steps": 40}),
        ("mrpp/LifelongRandom-32x32-16r-v0", {"max_steps": 40}),  # new goals mid-episode
        ("mrpp/Random-16x16-4r-v0", {"on_goal": "stay", "max_steps": 40}),
    ],
)
def test_batched_labels_are_the_policys_action_in_the_very_state(
    env_id, overrides, expert, policy_class
):
    """``BatchedGridEnv(expert=...)`` labels each state it returns with what ``cost_to_go``
    (through the world's own env, one world at a time) would do there; the worlds are driven by
    random actions, as a learner's states are."""
    from mrpp_bench.envs.torchrl_env import BatchedGridEnv

    env = BatchedGridEnv(env_id, num_worlds=3, seed=5, expert=expert, **overrides)
    generator = torch.Generator().manual_seed(0)
    td = env.reset()
    compared = moved = 0
    for _ in range(120):
        labels = td["robot", "expert_action"].numpy()
        mask = td["robot", "mask"].numpy()
        for i, world_env in enumerate(env.envs):
            names = list(world_env.possible_agents)
            policy = policy_class()  # a fresh one: the label may depend on the state alone
            policy.reset(world_env, {}, {name: {} for name in names})
            wanted = policy.act({}, {})
            for k, name in enumerate(names):
                assert (name in wanted) == bool(mask[i, k])
                if mask[i, k]:
                    assert labels[i, k] == wanted[name], (i, name)
                    compared += 1
                    moved += wanted[name] != (0 if world_env.config.action_set == "absolute" else 4)
        actions = torch.randint(0, 5, td["robot", "mask"].shape, generator=generator)
        td["robot", "action"] = actions
        td = env.step_and_maybe_reset(td)[1]
    assert compared > 300 and moved > 50
