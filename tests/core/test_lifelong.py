"""Lifelong rules (``on_goal="next"``): goal streams, arrivals that do not end an episode, and
the throughput and service-time metrics."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.baselines.policies import make_policy
from mrpp_bench.core.config import ConfigError, EnvConfig
from mrpp_bench.core.metrics import EpisodeTrace, episode_metrics
from mrpp_bench.core.search import bfs_distances, connected_components
from mrpp_bench.envs import MultiRobotGridEnv
from mrpp_bench.rollout import run_episode

LIFELONG = EnvConfig(
    height=7,
    width=10,
    map_kind="density",
    density=0.2,
    num_robots=5,
    goal_mode="random",
    on_goal="next",
    action_set="absolute",
    reward="sparse",
    max_steps=60,
)


def goal_sequences(env: MultiRobotGridEnv, seed: int, choose) -> dict[str, list[tuple]]:
    """Each robot's goals in the order they were issued, over a seeded episode."""
    _obs, infos = env.reset(seed=seed)
    seen = {agent: [info["goal"]] for agent, info in infos.items()}
    while env.agents:
        _obs, _rewards, _terms, _truncs, infos = env.step(choose(env, infos))
        for agent, info in infos.items():
            if info["goal"] != seen[agent][-1]:
                seen[agent].append(info["goal"])
    return seen


def toward_goal(env, infos):
    """Absolute action along the larger axis towards the goal (0 stay when on it)."""
    actions = {}
    for agent in env.agents:
        (r, c), (gr, gc) = infos[agent]["cell"], infos[agent]["goal"]
        if abs(gr - r) >= abs(gc - c) and gr != r:
            actions[agent] = 1 if gr < r else 2
        elif gc != c:
            actions[agent] = 3 if gc < c else 4
        else:
            actions[agent] = 0
    return actions


def random_actions(seed):
    rng = np.random.default_rng(seed)
    return lambda env, infos: {agent: int(rng.integers(5)) for agent in env.agents}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_seed_same_goal_sequence_whatever_the_actions(seed):
    env = MultiRobotGridEnv(LIFELONG.replace(map_kind="open", max_steps=120))
    greedy = goal_sequences(env, seed, toward_goal)
    wandering = goal_sequences(env, seed, random_actions(seed + 100))
    longer = 0
    for agent in greedy:
        a, b = greedy[agent], wandering[agent]
        short, long = (a, b) if len(a) <= len(b) else (b, a)
        assert long[: len(short)] == short, agent
        longer += len(long) > len(short)
    # The two ways of acting reached different numbers of goals: the check had teeth.
    assert longer > 0
    assert max(len(s) for s in greedy.values()) >= 3


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), robots=st.integers(1, 6))
def test_consecutive_goals_differ_and_lie_in_the_robots_component(seed, robots):
    env = MultiRobotGridEnv(LIFELONG.replace(num_robots=robots))
    sequences = goal_sequences(env, seed, random_actions(seed))
    world = env.world
    labels, _ = connected_components(world.obstacles)
    for k, agent in enumerate(env.possible_agents):
        goals = sequences[agent]
        start = tuple(world.scenario.starts[k])
        assert all(a != b for a, b in itertools.pairwise(goals))
        for goal in goals:
            assert not world.obstacles[goal]
            assert labels[goal] == labels[start]


def test_arrival_scores_and_gives_the_next_goal_without_ending_the_robot():
    env = MultiRobotGridEnv(LIFELONG.replace(map_kind="open", num_robots=3, max_steps=200))
    _obs, infos = env.reset(seed=4)
    arrivals = 0
    while env.agents:
        before = {agent: info["goal"] for agent, info in infos.items()}
        _obs, rewards, terms, truncs, infos = env.step(toward_goal(env, infos))
        for agent, info in infos.items():
            if info["cell"] == before[agent]:
                arrivals += 1
                assert rewards[agent] == 1.0
                assert info["goal"] != before[agent]
                assert info["goal_issued"] == env.world.t
                assert not terms[agent]
        if env.agents:
            assert len(env.agents) == 3  # nobody leaves the grid
    assert arrivals >= 3
    assert all(truncs.values()) and not any(terms.values())
    assert env.world.goals_reached.sum() == arrivals


def test_throughput_and_service_time_by_hand_on_a_two_cell_corridor():
    # Two free cells: the goals of the one robot alternate between them, so the episode is
    # known by hand: arrivals at steps 2, 5 and 6 with absolute actions below.
    config = EnvConfig(
        map_kind="ascii",
        map_text="..",
        num_robots=1,
        goal_mode="random",
        on_goal="next",
        action_set="absolute",
        reward="sparse",
        max_steps=6,
    )
    env = MultiRobotGridEnv(config)
    _obs, infos = env.reset(seed=0)
    start, goal = infos["robot_0"]["cell"], infos["robot_0"]["goal"]
    towards = 4 if goal[1] > start[1] else 3  # right or left
    away = 7 - towards
    trace = EpisodeTrace(infos)
    rewards_seen = []
    for action in (0, towards, 0, 0, away, towards):
        _obs, rewards, terms, truncs, infos = env.step({"robot_0": action})
        trace.record(infos, rewards)
        rewards_seen.append(rewards["robot_0"])
    assert rewards_seen == [0.0, 1.0, 0.0, 0.0, 1.0, 1.0]
    metrics = episode_metrics(trace)
    assert metrics.throughput == pytest.approx(3 / 6)
    assert metrics.goals_per_robot == 3
    assert metrics.service_time == pytest.approx((2 + 3 + 1) / 3)
    assert metrics.service_lb == 1.0
    assert truncs["robot_0"] and not terms["robot_0"]


def test_service_lower_bound_is_the_distance_from_the_cell_at_issue():
    env = MultiRobotGridEnv(LIFELONG.replace(map_kind="open", num_robots=2, max_steps=150))
    _obs, infos = env.reset(seed=7)
    world = env.world
    checked = 0
    while env.agents:
        _obs, _rewards, _terms, _truncs, infos = env.step(toward_goal(env, infos))
        for k, agent in enumerate(env.possible_agents):
            info = infos[agent]
            if info["goal_issued"] == world.t and world.t > 0:
                dist = bfs_distances(world.obstacles, info["goal"])
                assert info["optimal_length"] == dist[info["cell"]]
                assert world.goal_lb[k] == info["optimal_length"]
                checked += 1
    assert checked >= 2


def test_lifelong_needs_random_goals():
    with pytest.raises(ConfigError, match="goal_mode='random'"):
        EnvConfig(on_goal="next", goal_mode="upper_right")


def test_other_rules_do_not_count_a_second_arrival():
    env = MultiRobotGridEnv(LIFELONG.replace(map_kind="open", on_goal="stay"))
    _obs, infos = env.reset(seed=1)
    assert "goals_reached" not in infos["robot_0"]
    while env.agents:
        _obs, _rewards, _terms, _truncs, infos = env.step(toward_goal(env, infos))
    assert env.world.goals_reached.max() <= 1
    assert np.array_equal(env.world.goals, env.world.scenario.goals)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31), band=st.integers(1, 4))
def test_lifelong_goals_on_warehouse_maps_lie_in_the_side_bands(seed, band):
    """Every goal a warehouse robot is given, first or drawn on arrival, lies in the free
    bands at the left and right sides (``band_width`` columns each)."""
    config = LIFELONG.replace(
        map_kind="warehouse", height=12, width=20, num_robots=4, band_width=band, max_steps=80
    )
    env = MultiRobotGridEnv(config)
    result = run_episode(env, make_policy("pibt"), seed)
    inside = lambda cell: cell[1] < band or cell[1] >= 20 - band  # noqa: E731
    robots = result.trace.robots.values()
    assert all(inside(goal) for robot in robots for goal in robot.goal_cells)
    assert sum(robot.goals_reached for robot in robots) >= 4  # goals drawn on arrival
    # Many more draws from the streams themselves, each from the last goal drawn.
    world = env.world
    for robot in range(config.num_robots):
        goal = world.goals[robot]
        for _ in range(60):
            goal = world.goal_streams.draw(robot, np.asarray(goal))
            assert inside(goal) and not world.obstacles[goal]
