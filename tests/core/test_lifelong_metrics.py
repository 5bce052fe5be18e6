"""Lifelong metrics that count every goal, on hand-made episodes against a plain reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrpp_bench
from mrpp_bench.core.metrics import EpisodeTrace, episode_metrics, throughput_curve


def info(cell, goal, reached_so_far, issued, bound):
    return {
        "cell": cell,
        "goal": goal,
        "heading": 0,
        "steps": 0,
        "optimal_length": bound,
        "collided": 0,
        "reached": reached_so_far > 0,
        "goals_reached": reached_so_far,
        "goal_issued": issued,
    }


def reference(events, length, robots, first_bounds):
    """Plain reference: ``events[r]`` = [(arrival step, next goal's bound), ...]."""
    services, opened = [], []
    for r in range(robots):
        issued, bound = 0, first_bounds[r]
        for step, next_bound in events.get(r, []):
            services.append((step - issued, bound))
            issued, bound = step, next_bound
        opened.append((length - issued, bound))
    every = services + opened
    return {
        "throughput": len(services) / length,
        "goals_per_robot": len(services) / robots,
        "service_time": np.mean([s for s, _ in services]) if services else math.nan,
        "service_time_all": np.mean([s for s, _ in every]),
        "service_lb_all": np.mean([b for _, b in every]),
        "open_age": np.mean([s for s, _ in opened]),
        "robots_no_goal": sum(1 for r in range(robots) if not events.get(r)),
    }


def play(events, length, robots, first_bounds):
    """An ``EpisodeTrace`` of infos that report the arrivals of ``events``."""
    start = {f"robot_{r}": info((0, r), (5, r), 0, 0, first_bounds[r]) for r in range(robots)}
    trace = EpisodeTrace(start)
    state = {r: [0, 0, first_bounds[r], 0] for r in range(robots)}  # reached, issued, bound, k
    for t in range(1, length + 1):
        infos = {}
        for r in range(robots):
            done, issued, bound, k = state[r]
            todo = events.get(r, [])
            if k < len(todo) and todo[k][0] == t:
                done, issued, bound, k = done + 1, t, todo[k][1], k + 1
            state[r] = [done, issued, bound, k]
            infos[f"robot_{r}"] = info((t % 3, r), (5 + done, r), done, issued, bound)
        trace.record(infos)
    return trace


def test_a_stranded_robot_counts_at_its_age_beside_the_goals_reached():
    # Robot 0 serves goals at steps 4 and 10 (bounds 3, then 5, then 2 open); robot 1 never
    # arrives (its first goal, bound 6, open for the whole 40 steps).
    events = {0: [(4, 5), (10, 2)]}
    trace = play(events, 40, 2, [3, 6])
    episode = episode_metrics(trace)
    want = reference(events, 40, 2, [3, 6])
    assert episode.service_time == pytest.approx(want["service_time"]) == 5.0  # (4 + 6) / 2
    # Every goal: 4, 6, then the open ones at their ages: 30 (robot 0) and 40 (robot 1).
    assert episode.service_time_all == pytest.approx(want["service_time_all"]) == 20.0
    assert episode.service_lb_all == pytest.approx(want["service_lb_all"]) == 4.0
    assert episode.open_goals == 2 and episode.open_age == pytest.approx(35.0)
    assert episode.robots_no_goal == want["robots_no_goal"] == 1
    assert episode.throughput == pytest.approx(2 / 40)


def test_the_congestion_curve_shows_a_jam_the_mean_hides():
    # 64 steps: 8 arrivals in the first 32, none after.
    events = {r: [(2 + 3 * r, 4)] for r in range(8)}
    trace = play(events, 64, 8, [4] * 8)
    assert throughput_curve(trace, 32).tolist() == [8 / 32, 0.0]
    episode = episode_metrics(trace)
    assert episode.throughput_min_window == 0.0
    assert episode.throughput_last_window == 0.0
    assert episode.throughput == pytest.approx(8 / 64)


@settings(max_examples=40, deadline=None)
@given(
    robots=st.integers(1, 4),
    length=st.integers(1, 70),
    data=st.data(),
)
def test_lifelong_metrics_match_the_reference_on_random_arrivals(robots, length, data):
    events = {}
    for r in range(robots):
        steps = sorted(data.draw(st.sets(st.integers(1, length), max_size=6), label=f"r{r}"))
        events[r] = [(s, data.draw(st.integers(1, 9))) for s in steps]
    bounds = [data.draw(st.integers(1, 9)) for _ in range(robots)]
    trace = play(events, length, robots, bounds)
    episode = episode_metrics(trace)
    want = reference(events, length, robots, bounds)
    for key, value in want.items():
        got = getattr(episode, key)
        if isinstance(value, float) and math.isnan(value):
            assert math.isnan(got), key
        else:
            assert got == pytest.approx(value), key
    curve = throughput_curve(trace, 16)
    arrivals = np.zeros(length)
    for r in range(robots):
        for s, _ in events[r]:
            arrivals[s - 1] += 1
    if length >= 16:
        whole = length // 16 * 16
        assert curve.tolist() == pytest.approx(
            (arrivals[:whole].reshape(-1, 16).sum(1) / 16).tolist()
        )
    else:  # shorter than a window: one window of the episode's length
        assert curve.tolist() == pytest.approx([arrivals.sum() / length])


def test_a_played_lifelong_episode_reports_every_goal():
    from mrpp_bench.baselines import make_policy
    from mrpp_bench.experiments.runner import run_episode

    env = mrpp_bench.make("mrpp/LifelongRandom-32x32-16r-v0", max_steps=64)
    episode = run_episode(env, make_policy("pibt"), seed=0).episode
    assert episode.open_goals == 16
    # Open goals count at their age so far, which may be below their bound.
    assert episode.service_time_all > 0 and episode.service_lb_all > 0
    assert 0 <= episode.open_age <= 64
    assert 0 <= episode.robots_no_goal <= 16
    assert episode.throughput_min_window <= episode.throughput
