"""Invariants over random configs and action sequences (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mrpp_bench.core.config import EnvConfig
from mrpp_bench.envs import MultiRobotGridEnv
from mrpp_bench.envs.mrpp_env import HEADING_NAMES

OPPOSITE = {"up": "down", "down": "up", "left": "right", "right": "left"}
LEFT_OF = {"up": "left", "left": "down", "down": "right", "right": "up"}
ABSOLUTE = {1: "up", 2: "down", 3: "left", 4: "right"}
ACTION_TERM = {0: 0.1, 1: -0.1, 2: -0.1, 3: -0.2, 4: -0.2}


def expected_reward(config, action, before, after):
    """The rewards of docs/rules.md, written again from the logged infos only."""
    if config.reward == "sparse":
        return 1.0 if after["reached"] else 0.0
    if after["collided"]:
        return -10.0
    if after["reached"]:
        if config.reward == "paper":
            return 100.0
        return 100.0 * min(1.0, after["optimal_length"] / after["steps"])
    goal = before["goal"]
    closer = math.dist(before["cell"], goal) > math.dist(after["cell"], goal)
    reward = 0.2 if closer else -0.2
    if config.action_set == "relative":
        relative = action
    elif action == 0:
        relative = 4
    else:
        heading, move = HEADING_NAMES[before["heading"]], ABSOLUTE[action]
        if move == heading:
            relative = 0
        elif move == LEFT_OF[heading]:
            relative = 1
        elif move == OPPOSITE[heading]:
            relative = 3
        else:
            relative = 2
    return reward + ACTION_TERM[relative]


configs = st.builds(
    EnvConfig,
    height=st.integers(3, 8),
    width=st.integers(3, 11),
    map_kind=st.sampled_from(["density", "open", "blocks"]),
    density=st.floats(0.0, 0.3),
    max_blocks=st.integers(0, 6),
    num_robots=st.integers(1, 6),
    goal_mode=st.sampled_from(["random", "upper_right"]),
    num_moving=st.integers(0, 3),
    moving_model=st.sampled_from(["bounce", "random_walk"]),
    action_set=st.sampled_from(["absolute", "relative"]),
    view=st.sampled_from(["global", "local"]),
    view_radius=st.integers(1, 3),
    reward=st.sampled_from(["paper", "paper_astar", "sparse"]),
    on_goal=st.just("remove"),
    collision=st.sampled_from(["continue", "terminate"]),
    max_steps=st.integers(1, 40),
    max_retries=st.just(200),
)


def configs_with_on_goal():
    return configs.flatmap(
        lambda c: st.sampled_from(
            ["remove", "stay"] if c.goal_mode == "random" else ["remove"]
        ).map(lambda on_goal: c.replace(on_goal=on_goal))
    )


def assert_bodies_apart(world):
    robots = world.positions[world.on_grid]
    cells = [tuple(c) for c in robots.tolist()] + [
        tuple(c) for c in world.moving_positions.tolist()
    ]
    assert len(cells) == len(set(cells)), "two bodies share a cell"
    if len(robots):
        assert not world.obstacles[robots[:, 0], robots[:, 1]].any(), "a robot is in a wall"
    if len(world.moving_positions):
        m = world.moving_positions
        assert not world.obstacles[m[:, 0], m[:, 1]].any(), "a moving obstacle is in a wall"


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    config=configs_with_on_goal(),
    seed=st.integers(0, 2**32 - 1),
    actions=st.lists(st.integers(0, 4), min_size=40, max_size=40),
)
def test_world_invariants_and_rewards(config, seed, actions):
    # Keep only configs that can be satisfied; ConfigError for the rest is tested elsewhere.
    free = config.height * config.width * (1 - config.density)
    assume(config.num_robots + config.moving_range[1] * 2 + 2 <= free / 2)
    env = MultiRobotGridEnv(config)
    _, infos = env.reset(seed=seed)
    assert_bodies_apart(env.world)
    step = 0
    while env.agents:
        before_agents = set(env.agents)
        chosen = {a: actions[(step + i) % len(actions)] for i, a in enumerate(env.agents)}
        obs, rewards, terms, truncs, new_infos = env.step(chosen)
        step += 1
        assert set(rewards) == set(terms) == set(truncs) == set(new_infos) == before_agents
        assert set(env.agents) <= before_agents, "an agent came back"
        assert set(env.agents) == {a for a in before_agents if not (terms[a] or truncs[a])}
        assert_bodies_apart(env.world)
        for agent in before_agents:
            want = expected_reward(config, chosen[agent], infos[agent], new_infos[agent])
            assert math.isclose(rewards[agent], want, abs_tol=1e-9), (agent, rewards[agent], want)
            if (
                new_infos[agent]["collided"] == 0
                and new_infos[agent]["cell"] != infos[agent]["cell"]
            ):
                (r0, c0), (r1, c1) = infos[agent]["cell"], new_infos[agent]["cell"]
                assert abs(r0 - r1) + abs(c0 - c1) == 1, "robots move one cell at a time"
            assert obs[agent].dtype == np.float32
        infos = {**infos, **new_infos}
    assert step <= config.max_steps
