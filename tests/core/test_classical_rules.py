"""Classical MAPF (``on_goal="nothing"``): golden maps, invariants under random play, rewards
and metrics against plain references written here."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrpp_bench
from mrpp_bench.core.metrics import EpisodeTrace, episode_metrics, robot_metrics
from mrpp_bench.core.rewards import PAPER_GOAL, compute_rewards
from tests.worlds import DOWN, LEFT, RIGHT, STAY, UP, world_from_arrays, world_from_picture

ROW = "....."


def test_a_robot_on_its_goal_stays_live_steps_off_and_comes_back():
    # Robot 0 stands on its goal (0, 1); robot 1 passes through it to (0, 0) in one step
    # and robot 0 must step aside first: the field's rule lets it.
    world = world_from_picture(
        """
        1...
        ...0
        """,
        {0: (1, 3), 1: (0, 3)},
        on_goal="nothing",
    )
    assert world.reached.tolist() == [True, False]
    # Robot 0 steps off its goal (up), robot 1 moves right.
    out = world.step(np.array([UP, RIGHT]))
    assert world.live.all(), "no robot leaves before every robot stands on its goal"
    assert world.reached.tolist() == [False, False]
    assert out.reached.tolist() == [False, False]
    # Robot 0 back to its goal; robot 1 goes on.
    world.step(np.array([DOWN, RIGHT]))
    assert world.reached.tolist() == [True, False] and world.arrival_t.tolist() == [2, 0]
    assert world.live.all()
    out = world.step(np.array([STAY, RIGHT]))
    assert out.reached.tolist() == [False, True], "an arrival is a step onto the goal"
    assert world.reached.all() and not world.live.any(), "solved: every robot is done at once"
    assert world.arrival_t.tolist() == [2, 3]


def test_the_episode_goes_on_while_one_robot_is_off_its_goal():
    world = world_from_picture("0.1..", {0: (0, 1), 1: (0, 4)}, on_goal="nothing")
    world.step(np.array([RIGHT, STAY]))
    assert world.reached.tolist() == [True, False] and world.live.all()
    world.step(np.array([RIGHT, RIGHT]))  # robot 0 overshoots: it left its goal
    assert world.reached.tolist() == [False, False]
    world.step(np.array([LEFT, RIGHT]))
    assert world.reached.tolist() == [True, True] and not world.live.any()
    assert world.arrival_t.tolist() == [3, 3] and world.goals_reached.tolist() == [2, 1]


def test_a_robot_may_not_be_parked_under_nothing_but_is_under_stay():
    # The same moves under "stay": robot 0's first arrival is final, so it never leaves.
    picture = "0.1.."
    goals = {0: (0, 1), 1: (0, 4)}
    stay = world_from_picture(picture, goals, on_goal="stay")
    stay.step(np.array([RIGHT, STAY]))
    assert not stay.live[0] and stay.live[1]
    classical = world_from_picture(picture, goals, on_goal="nothing")
    classical.step(np.array([RIGHT, STAY]))
    assert classical.live.all()


def test_all_robots_on_their_goals_at_the_start_are_solved_after_one_step_of_waiting():
    world = world_from_picture("01.", {0: (0, 0), 1: (0, 1)}, on_goal="nothing")
    assert world.reached.all() and world.live.all()
    world.step(np.array([STAY, STAY]))
    assert not world.live.any() and world.arrival_t.tolist() == [0, 0]


def test_a_collided_robot_under_terminate_still_counts_where_it_stands():
    world = world_from_picture(
        "0#1.", {0: (0, 0), 1: (0, 3)}, on_goal="nothing", collision="terminate"
    )
    world.step(np.array([RIGHT, STAY]))  # robot 0 walks into the wall on its goal
    assert not world.live[0] and world.reached[0] and world.live[1]
    world.step(np.array([STAY, RIGHT]))
    assert not world.live.any() and world.reached.all(), "solved with the stopped robot home"


def _episode(env, seed, rng):
    """Random play: per step the actions, cells, rewards, terms, truncs and infos."""
    _obs, infos = env.reset(seed=seed)
    log = []
    while env.agents:
        actions = {a: int(rng.integers(5)) for a in env.agents}
        before = {a: infos[a]["cell"] for a in env.agents}
        _obs, rewards, terms, truncs, infos = env.step(actions)
        log.append((before, rewards, terms, truncs, infos))
    return log


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    robots=st.integers(1, 6),
    height=st.integers(2, 6),
    width=st.integers(2, 7),
    reward=st.sampled_from(["sparse", "paper", "paper_astar"]),
)
def test_random_play_keeps_the_classical_invariants(seed, robots, height, width, reward):
    if robots * 2 > height * width:
        return
    env = mrpp_bench.make(
        "mrpp/Random-16x16-4r-v0",
        map_kind="open",
        height=height,
        width=width,
        num_robots=robots,
        on_goal="nothing",
        reward=reward,
        max_steps=30,
    )
    rng = np.random.default_rng(seed)
    log = _episode(env, seed, rng)
    world = env.unwrapped.world
    goals = {f"robot_{i}": tuple(world.goals[i].tolist()) for i in range(robots)}
    on_goal_start = {
        a: world.scenario.starts[i].tolist() == list(goals[a]) for i, a in enumerate(goals)
    }
    for k, (_before, _rewards, terms, truncs, infos) in enumerate(log):
        # Every robot acts at every step until the end: nobody finishes alone.
        assert set(infos) == set(goals)
        cells = [infos[a]["cell"] for a in goals]
        assert len(set(cells)) == len(cells), "two robots share a cell"
        on = {a: infos[a]["cell"] == goals[a] for a in goals}
        assert all(infos[a]["reached"] == on[a] for a in goals), "reached means on its goal now"
        last = k == len(log) - 1
        solved = all(on.values())
        assert all(terms[a] == (last and solved) for a in goals)
        assert all(truncs[a] == (last and not solved) for a in goals)
        if not last:
            assert not solved, "an episode ends at the first step when all stand on goals"
    if reward == "sparse":
        # Goal rewards telescope: +1 onto the goal, -1 off it.
        for a in goals:
            total = sum(step[1][a] for step in log)
            assert total == int(log[-1][4][a]["reached"]) - int(on_goal_start[a])


def _reference_costs(cells, goal, steps):
    """A robot's classical cost from its cells ``cells[0..T]``: the time of its last arrival
    on ``goal`` after which it never left (``steps`` if it ends elsewhere)."""
    if cells[-1] != goal:
        return steps
    t = len(cells) - 1
    while t > 0 and cells[t - 1] == goal:
        t -= 1
    return t


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), robots=st.integers(1, 5))
def test_metrics_of_random_classical_episodes_match_a_plain_reference(seed, robots):
    env = mrpp_bench.make(
        "mrpp/Random-16x16-4r-v0",
        map_kind="open",
        height=3,
        width=4,
        num_robots=robots,
        on_goal="nothing",
        max_steps=25,
    )
    _obs, infos = env.reset(seed=seed)
    trace = EpisodeTrace(infos)
    rng = np.random.default_rng(seed)
    history = {a: [infos[a]["cell"]] for a in infos}
    goals = {a: infos[a]["goal"] for a in infos}
    lower = {a: infos[a]["optimal_length"] for a in infos}
    while env.agents:
        _obs, rewards, _terms, _truncs, infos = env.step(
            {a: int(rng.integers(5)) for a in env.agents}
        )
        trace.record(infos, rewards)
        for a, info in infos.items():
            history[a].append(info["cell"])
    episode = episode_metrics(trace)
    length = len(history["robot_0"]) - 1
    costs = {a: _reference_costs(history[a], goals[a], length) for a in history}
    home = [history[a][-1] == goals[a] for a in history]
    assert episode.success == all(home)
    assert episode.reached_fraction == pytest.approx(sum(home) / robots)
    assert episode.sum_of_costs == sum(costs.values())
    assert episode.makespan == max(costs.values())
    assert episode.soc_over_lb == pytest.approx(sum(costs.values()) / sum(lower.values()))
    assert [m.arrival for m in robot_metrics(trace)] == [costs[a] for a in history]


def test_a_hand_made_classical_episode_has_the_field_costs():
    # Robot 0 arrives at step 1, steps aside at step 2 to let robot 1 through its goal, and
    # is back at step 4: its cost is 4, not 1. Robot 1 arrives at step 3. SoC 7, makespan 4.
    world = world_from_arrays(
        np.zeros((2, 4), dtype=bool),
        np.array([[0, 0], [0, 3]]),
        np.array([[0, 1], [0, 0]]),
        on_goal="nothing",
    )
    for step in ((RIGHT, LEFT), (DOWN, LEFT), (STAY, LEFT)):
        world.step(np.array(step))
        assert world.live.all()
    assert world.reached.tolist() == [False, True]
    world.step(np.array([UP, STAY]))
    assert not world.live.any()
    assert world.arrival_t.tolist() == [4, 3]
    assert world.goals_reached.tolist() == [2, 1]


def test_rewards_of_leaving_a_goal_take_back_the_arrival():
    ones = np.ones(2, dtype=bool)
    none = np.zeros(2, dtype=bool)
    cells = np.zeros((2, 2), dtype=np.int64)
    args = (cells, cells, cells, np.zeros(2, dtype=np.int64), none, none)
    sparse = compute_rewards(
        "sparse", *args, np.array([3, 3]), np.array([3, 3]), ones, np.array([3, 3])
    )
    assert sparse.tolist() == [-1.0, -1.0]
    # paper_astar's arrival was worth 100 * L*/T with T its own steps: 100 * 3/6 = 50.
    astar = compute_rewards(
        "paper_astar",
        *args,
        np.array([9, 9]),
        np.array([3, 3]),
        np.array([True, False]),
        np.array([6, 6]),
    )
    assert astar[0] == pytest.approx(-50.0)
    paper = compute_rewards(
        "paper",
        *args,
        np.array([9, 9]),
        np.array([3, 3]),
        np.array([True, False]),
        np.array([6, 6]),
    )
    assert paper[0] == -PAPER_GOAL and paper[1] != -PAPER_GOAL


def test_paper_rewards_of_arriving_leaving_and_coming_back():
    # Robot 0 arrives (step 1), leaves (2) and comes back (3): +100, -100, +100 in goal
    # terms, while robot 1 is still on its way (the episode ends when it arrives, step 4).
    env = mrpp_bench.make(
        "mrpp/Random-16x16-4r-v0",
        map_kind="ascii",
        map_text=".....\n.....",
        num_robots=2,
        on_goal="nothing",
        reward="paper",
        action_set="absolute",
        max_steps=10,
    )
    env.unwrapped._scen_cells = (np.array([[0, 0], [1, 4]]), np.array([[0, 1], [1, 0]]))
    env.reset(seed=0)
    rewards = []
    for action in (4, 4, 3, 0):  # right onto the goal, right off it, left back, stay
        _, r, terms, _, _ = env.step({"robot_0": action, "robot_1": 3})
        rewards.append(r["robot_0"])
    assert rewards[:3] == [PAPER_GOAL, -PAPER_GOAL, PAPER_GOAL]
    assert terms == {"robot_0": True, "robot_1": True}


@pytest.mark.parametrize("env_id", ["mrpp/RoomsMAPF-33x33-64r-v1", "mrpp/MazeMAPF-31x31-32r-v1"])
def test_mapf_v1_ids_play_the_classical_rule_and_v0_the_parking_rule(env_id):
    assert mrpp_bench.make(env_id).config.on_goal == "nothing"
    assert mrpp_bench.make(env_id.replace("-v1", "-v0")).config.on_goal == "stay"
