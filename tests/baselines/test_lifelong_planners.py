"""Planners on lifelong ids (``on_goal="next"``): they follow each new goal; the one-shot
solvers refuse; the windowed planner's options are checked."""

from __future__ import annotations

import pytest

import mrpp_bench
from mrpp_bench.baselines import make_policy
from mrpp_bench.baselines.prioritized import Reservations, space_time_astar
from mrpp_bench.core.config import ConfigError, EnvConfig
from mrpp_bench.envs import MultiRobotGridEnv
from mrpp_bench.experiments.runner import run_episode

LIFELONG = EnvConfig(
    height=10,
    width=13,
    map_kind="density",
    density=0.1,
    num_robots=6,
    goal_mode="random",
    on_goal="next",
    action_set="absolute",
    view="local",
    view_radius=2,
    reward="sparse",
    max_steps=80,
)


@pytest.mark.parametrize("method", ["pibt", "astar", "dstar_lite", "prioritized", "windowed"])
@pytest.mark.parametrize("moving", [0, 2])
def test_planners_follow_each_new_goal(method, moving):
    config = LIFELONG.replace(num_moving=moving, moving_model="random_walk") if moving else LIFELONG
    env = MultiRobotGridEnv(config)
    result = run_episode(env, make_policy(method), seed=5)
    episode = result.episode
    # A method that kept heading for its first goal would reach at most one per robot.
    assert episode.goals_per_robot >= 2.5, (method, episode.goals_per_robot)
    assert episode.length == config.max_steps
    assert episode.service_time >= episode.service_lb >= 1


@pytest.mark.parametrize("method", ["lacam", "cbs", "lns"])
def test_one_shot_solvers_refuse_lifelong_ids_naming_the_methods_that_apply(method):
    policy_class = type(make_policy(method))
    why = policy_class.applies_to(LIFELONG)
    assert why is not None and "pibt" in why and "windowed" in why
    assert policy_class.applies_to(LIFELONG.replace(on_goal="remove")) is None


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"window": 0}, "window must be"),
        ({"period": 0}, "period must be"),
        ({"window": 4, "period": 5}, "period=5 is longer than window=4"),
        ({"window": 2.5}, "window must be"),
    ],
)
def test_windowed_options_are_checked(options, message):
    with pytest.raises(ValueError, match=message):
        make_policy("windowed", **options)


def test_a_window_ends_the_search_at_its_length_with_the_cost_to_go_counted():
    # An open 1x12 corridor: the goal is 10 steps away; a window of 4 ends after 4 moves.
    import numpy as np

    obstacles = np.zeros((1, 12), dtype=bool)
    plan = space_time_astar(
        obstacles, (0, 0), (0, 10), Reservations(obstacles.shape), False, 64, 1000, window=4
    )
    assert [tuple(c) for c in plan.path.tolist()] == [(0, k) for k in range(5)]
    full = space_time_astar(
        obstacles, (0, 0), (0, 10), Reservations(obstacles.shape), False, 64, 1000
    )
    assert len(full.path) == 11


def test_windowed_replans_every_period():
    env = MultiRobotGridEnv(LIFELONG)
    policy = make_policy("windowed", window=6, period=3)
    run_episode(env, policy, seed=2)
    replans = [stats.replans for stats in policy.stats.values()]
    # Full replans every 3 steps over 80 steps: at least 26 each, new-goal replans on top.
    assert min(replans) >= 80 // 3 - 1


@pytest.mark.parametrize("method", ["windowed", "prioritized"])
def test_planned_schedules_never_run_through_a_robot_that_found_no_plan(method):
    # With many robots, a robot given a new goal sometimes finds no way around the others'
    # schedules; it then waits, and everyone plans again holding it: no robot collides.
    env = mrpp_bench.make("mrpp/LifelongRandom-32x32-64r-v0", max_steps=120)
    result = run_episode(env, make_policy(method), seed=0)
    assert result.episode.collisions_robot == 0
    assert result.episode.goals_per_robot > 2


def test_a_lifelong_id_stays_lifelong():
    with pytest.raises(ConfigError, match="fixes on_goal='next'"):
        mrpp_bench.make("mrpp/LifelongRooms-33x33-16r-v0", on_goal="remove")
