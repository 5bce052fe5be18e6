from __future__ import annotations

import numpy as np
import pytest

import mrpp_bench
from mrpp_bench.baselines import make_policy
from mrpp_bench.baselines.policies import move_to_action
from mrpp_bench.experiments.runner import run_episode


@pytest.mark.parametrize(
    ("target", "heading", "absolute", "relative"),
    [
        ((4, 5), 0, 0, 4),
        ((3, 5), 0, 1, 0),
        ((4, 4), 0, 3, 1),
        ((4, 6), 0, 4, 2),
        ((5, 5), 0, 2, 3),
        ((4, 6), 1, 4, 1),
        ((3, 5), 3, 1, 1),
    ],
)
def test_move_to_action(target, heading, absolute, relative):
    assert move_to_action((4, 5), target, heading, "absolute") == absolute
    assert move_to_action((4, 5), target, heading, "relative") == relative


@pytest.mark.parametrize("method", ["astar", "dstar_lite", "prioritized"])
def test_planners_solve_static_episodes_without_collisions(method):
    for seed in range(4):
        result = run_episode("mrpp/PaperStatic-v0", make_policy(method), seed)
        assert result.episode.success, (method, seed)
        assert result.episode.collisions_robot == result.episode.collisions_wall == 0
        for row in result.robots:
            assert row.expansions > 0
            assert row.path_length >= row.optimal_length
        assert result.episode.search_range_planner > 0


def test_astar_paths_are_optimal_alone():
    env = mrpp_bench.make("mrpp/PaperStatic-v0", num_robots=1)
    for seed in range(5):
        result = run_episode(env, make_policy("astar"), seed)
        row = result.robots[0]
        assert row.reached and row.path_length == row.optimal_length == row.steps


@pytest.mark.parametrize("method", ["astar", "dstar_lite", "prioritized", "random"])
def test_same_seed_same_metrics(method):
    a = run_episode("mrpp/PaperDynamic-v0", make_policy(method), 7)
    b = run_episode("mrpp/PaperDynamic-v0", make_policy(method), 7)

    def strip(rows):
        return [{k: v for k, v in r.as_dict().items() if k != "decision_ms"} for r in rows]

    assert strip(a.robots) == strip(b.robots)


def test_dstar_lite_replans_around_moving_obstacles():
    replans = bypasses = 0
    for seed in range(6):
        result = run_episode("mrpp/PaperDynamic-v0", make_policy("dstar_lite"), seed)
        replans += result.episode.replans
        bypasses += result.episode.bypasses
        assert result.episode.reached_fraction == 1.0
    assert replans > 0 and 0 < bypasses <= replans


def test_planners_work_with_absolute_actions_and_local_views():
    env = mrpp_bench.make("mrpp/Random-16x16-4r-v0")
    for method in ("dstar_lite", "prioritized"):
        result = run_episode(env, make_policy(method), 3)
        assert result.episode.reached_fraction == 1.0, method
    # A* never replans: robots meeting head-on wait for ever, but never collide.
    result = run_episode(env, make_policy("astar"), 3)
    assert result.episode.collisions_robot == 0 and result.env_id == "mrpp/Random-16x16-4r-v0"


def test_unknown_method():
    with pytest.raises(ValueError, match="unknown method 'dqn'"):
        make_policy("dqn")


def test_searched_cells_match_expansions_for_astar():
    result = run_episode("mrpp/PaperOpen-v0", make_policy("astar"), 0)
    for agent, robot in result.trace.robots.items():
        searched = np.concatenate(robot.searched_per_step)
        assert len(searched) == robot.expansions, agent


def test_dstar_lite_reports_its_reset_plan_in_the_first_step():
    env = mrpp_bench.make("mrpp/PaperDynamic-v0")
    observations, infos = env.reset(seed=2)
    policy = make_policy("dstar_lite")
    policy.reset(env, observations, infos, 2)
    at_reset = {agent: len(policy._pending[agent]) for agent in infos}
    policy.act(observations, infos)
    for agent in infos:
        assert len(policy.searched[agent]) >= at_reset[agent] > 0
