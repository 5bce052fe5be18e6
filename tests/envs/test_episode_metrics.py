"""Scripted episodes on a fixed MovingAI map and ``.scen``: MAPF arrival metrics, start == goal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrpp_bench.core.metrics import EpisodeTrace, episode_metrics, robot_metrics
from mrpp_bench.envs import MultiRobotGridEnv

STAY, UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3, 4  # absolute actions

# 3 rows x 6 columns; robots go around the wall.
MAP = "type octile\nheight 3\nwidth 6\nmap\n......\n.@@@@.\n......\n"


def make_env(tmp_path, entries, **overrides):
    """``entries``: ``((start_row, start_col), (goal_row, goal_col))`` per robot."""
    map_path, scen_path = tmp_path / "m.map", tmp_path / "m.map.scen"
    map_path.write_text(MAP)
    lines = ["version 1"] + [
        f"0\tm.map\t6\t3\t{sc}\t{sr}\t{gc}\t{gr}\t0" for (sr, sc), (gr, gc) in entries
    ]
    scen_path.write_text("\n".join(lines) + "\n")
    config = dict(
        map_kind="movingai",
        map_path=str(map_path),
        scen_path=str(scen_path),
        num_robots=len(entries),
        goal_mode="random",
        action_set="absolute",
        view="global",
        reward="sparse",
        max_steps=30,
    )
    return MultiRobotGridEnv(**{**config, **overrides})


def play(env, plans):
    """Run per-robot action lists (a robot's list must bring it to its goal); return the trace
    and the per-step ``terminations`` dicts."""
    _, infos = env.reset(seed=0)
    trace = EpisodeTrace(infos)
    terminations = []
    t = 0
    while env.agents:
        actions = {a: plans[a][t] for a in env.agents}
        _, rewards, terms, _, infos = env.step(actions)
        trace.record(infos, rewards)
        terminations.append(terms)
        t += 1
    return trace, terminations


def test_makespan_and_sum_of_costs_with_a_robot_left_on_its_goal(tmp_path):
    env = make_env(tmp_path, [((0, 0), (0, 2)), ((2, 0), (0, 5))], on_goal="stay")
    plans = {
        "robot_0": [RIGHT, RIGHT],
        # Waits before arriving count (MAPF): two waits, then around the wall.
        "robot_1": [STAY, STAY] + [RIGHT] * 5 + [UP] * 2,
    }
    trace, terminations = play(env, plans)
    # robot_0 arrived first and stays on the grid, an obstacle, while robot_1 goes on.
    assert terminations[len(plans["robot_0"]) - 1] == {"robot_0": True, "robot_1": False}
    assert env.world.on_grid.tolist() == [True, True]
    assert env.world.reached.all()
    # The clock of a robot waiting on its goal stopped at its arrival.
    assert env.world.steps.tolist() == [len(plans["robot_0"]), len(plans["robot_1"])]
    rows = {m.agent: m for m in robot_metrics(trace)}
    for agent, plan in plans.items():
        assert rows[agent].reached
        assert rows[agent].arrival == rows[agent].steps == len(plan)
        assert rows[agent].path_length == sum(a != STAY for a in plan)
    episode = episode_metrics(trace)
    assert episode.success
    assert episode.makespan == max(len(p) for p in plans.values())
    assert episode.sum_of_costs == sum(len(p) for p in plans.values())
    assert episode.length == len(plans["robot_1"])


@pytest.mark.parametrize("on_goal", ["stay", "remove"])
def test_a_robot_starting_on_its_goal_is_done_after_its_first_wait(tmp_path, on_goal):
    env = make_env(tmp_path, [((0, 0), (0, 0)), ((2, 0), (2, 3))], on_goal=on_goal)
    obs, infos = env.reset(seed=0)
    assert env.agents == ["robot_0", "robot_1"], "not done at reset"
    assert infos["robot_0"]["optimal_length"] == 0 and not infos["robot_0"]["reached"]
    assert obs["robot_0"][4, 0, 0] == obs["robot_0"][3, 0, 0] == 1  # goal under self
    plans = {"robot_0": [STAY], "robot_1": [RIGHT] * 3}
    trace, terminations = play(env, plans)
    assert terminations[0] == {"robot_0": True, "robot_1": False}
    assert env.world.on_grid[0] == (on_goal == "stay")
    row = {m.agent: m for m in robot_metrics(trace)}["robot_0"]
    assert row.reached and row.steps == 1
    assert row.arrival == 0, "MAPF cost of a robot that starts on its goal"
    assert row.path_length == 0 and math.isnan(row.path_ratio)
    assert episode_metrics(trace).sum_of_costs == 0 + len(plans["robot_1"])


def test_a_robot_starting_on_its_goal_that_moves_off_must_come_back(tmp_path):
    env = make_env(tmp_path, [((0, 0), (0, 0)), ((2, 0), (2, 4))])
    plans = {"robot_0": [RIGHT, LEFT], "robot_1": [RIGHT] * 4}
    trace, terminations = play(env, plans)
    assert terminations[0] == {"robot_0": False, "robot_1": False}
    assert terminations[1]["robot_0"]
    row = {m.agent: m for m in robot_metrics(trace)}["robot_0"]
    assert row.reached and row.arrival == row.steps == len(plans["robot_0"])
    assert np.array_equal(env.world.positions[0], env.world.goals[0])
