"""Metrics on hand-built traces."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.core.metrics import EpisodeTrace, episode_metrics, robot_metrics
from mrpp_bench.core.world import ROBOT, WALL


def info(cell, goal=(0, 3), steps=0, collided=0, reached=False, optimal=3):
    return {
        "cell": cell,
        "goal": goal,
        "steps": steps,
        "collided": collided,
        "reached": reached,
        "optimal_length": optimal,
        "heading": 0,
    }


def two_robot_trace():
    trace = EpisodeTrace({"robot_0": info((0, 0)), "robot_1": info((1, 3), optimal=1)})
    # Step 1: robot_0 moves right, robot_1 is blocked by a wall.
    trace.record_decision({"robot_0": [(0, 0), (0, 1), (0, 2)], "robot_1": [(1, 3), (0, 3)]})
    trace.record(
        {"robot_0": info((0, 1), steps=1), "robot_1": info((1, 3), steps=1, collided=WALL)}
    )
    # Step 2: robot_0 waits (robot collision), robot_1 arrives.
    trace.record(
        {
            "robot_0": info((0, 1), steps=2, collided=ROBOT),
            "robot_1": info((0, 3), steps=2, reached=True, optimal=1),
        }
    )
    # Steps 3, 4: robot_0 moves twice and arrives.
    trace.record({"robot_0": info((0, 2), steps=3)})
    trace.record({"robot_0": info((0, 3), steps=4, reached=True)})
    return trace


# Off-grid (negative) cells too: counts must be exact for any integer cells.
cells = st.tuples(st.integers(-6, 40), st.integers(-6, 70))


@settings(max_examples=60, deadline=None)
@given(
    walks=st.lists(st.lists(cells, min_size=1, max_size=8), min_size=1, max_size=4),
    searched=st.lists(st.lists(st.lists(cells, max_size=6), max_size=8), max_size=4),
)
def test_search_ranges_count_the_distinct_cells_of_plain_python_sets(walks, searched):
    """cells_searched, search_range_planner, _visited and their union against sets of tuples
    (the cells counted on masks over one bounding box: a cell outside the other set's box, a
    cell searched twice, a robot that searched nothing, negative cells)."""
    names = [f"robot_{k}" for k in range(len(walks))]
    trace = EpisodeTrace({a: info(walk[0]) for a, walk in zip(names, walks, strict=True)})
    steps = max(len(w) for w in walks) - 1
    per_robot = {a: [] for a in names}
    for t in range(max(steps, max((len(s) for s in searched), default=0))):
        step = {}
        for k, a in enumerate(names):
            if k < len(searched) and t < len(searched[k]):
                step[a] = searched[k][t]
                per_robot[a] += searched[k][t]
        trace.record_decision(step)
        if t < steps:
            trace.record(
                {
                    a: info(w[min(t + 1, len(w) - 1)], steps=t + 1)
                    for a, w in zip(names, walks, strict=True)
                }
            )
    visited = {c for a in names for c in trace.robots[a].cells}
    planner = {c for a in names for c in per_robot[a]}
    rows = {m.agent: m for m in robot_metrics(trace)}
    for a in names:
        assert rows[a].cells_searched == len(set(per_robot[a]))
        assert rows[a].cells_visited == len(set(trace.robots[a].cells))
        walk = trace.robots[a].cells  # moves: steps to a different cell, waits not counted
        assert rows[a].path_length == sum(p != q for p, q in itertools.pairwise(walk))
        assert trace.robots[a].searched == set(per_robot[a])
    episode = episode_metrics(trace)
    assert episode.search_range_planner == len(planner)
    assert episode.search_range_visited == len(visited)
    assert episode.search_range == len(planner | visited)


def test_rows_as_dicts_are_dataclasses_asdict():
    """The rows a results file gets: every field, the values as ``dataclasses.asdict`` gives
    them (as_dict skips its deep copy)."""
    trace = two_robot_trace()
    for row in [*robot_metrics(trace), episode_metrics(trace)]:
        got, want = row.as_dict(), dataclasses.asdict(row)
        assert list(got) == list(want)
        for key, value in want.items():  # NaN (a path ratio) equals NaN here
            assert got[key] == value or (value != value and got[key] != got[key]), key


def test_robot_rows():
    rows = {m.agent: m for m in robot_metrics(two_robot_trace())}
    r0, r1 = rows["robot_0"], rows["robot_1"]
    assert (r0.path_length, r0.steps, r0.arrival, r0.cells_visited) == (3, 4, 4, 4)
    assert r0.path_ratio == 1.0
    assert (r0.collisions_robot, r0.collisions_wall) == (1, 0)
    assert (r1.path_length, r1.path_ratio, r1.collisions_wall) == (1, 1.0, 1)
    assert r0.cells_searched == 3 and r1.cells_searched == 2


def test_episode_row_search_range_is_a_union():
    episode = episode_metrics(two_robot_trace())
    # Searched: (0,0) (0,1) (0,2) (1,3) (0,3); visited: (0,0) (0,1) (0,2) (0,3) (1,3).
    assert episode.search_range_planner == 5
    assert episode.search_range_visited == 5
    assert episode.search_range == 5  # not 5 + 5, and not 3 + 2
    assert episode.success and episode.makespan == 4 and episode.sum_of_costs == 4 + 2
    assert (episode.collisions_robot, episode.collisions_wall) == (1, 1)


def test_sum_of_costs_ignores_trailing_waits_on_the_goal():
    # A planner trace in which the robot reaches its goal at step 2 and waits there till step 5.
    trace = EpisodeTrace({"robot_0": info((0, 1))})
    cells = [(0, 2), (0, 3), (0, 3), (0, 3), (0, 3)]
    for t, cell in enumerate(cells, start=1):
        trace.record({"robot_0": info(cell, steps=t, reached=t == 5)})
    row = robot_metrics(trace)[0]
    assert row.arrival == 2 and row.steps == 5
    assert episode_metrics(trace).sum_of_costs == 2


def test_path_ratio_only_for_robots_that_reached():
    trace = EpisodeTrace({"robot_0": info((0, 0), optimal=3)})
    trace.record({"robot_0": info((0, 1), steps=1)})
    row = robot_metrics(trace)[0]
    assert not row.reached and math.isnan(row.path_ratio) and row.arrival == 1
    episode = episode_metrics(trace)
    assert not episode.success and episode.reached_fraction == 0.0


def test_learned_policy_search_range_is_its_visited_cells():
    trace = EpisodeTrace({"robot_0": info((0, 0))})
    trace.record_decision({"robot_0": np.zeros((0, 2))})
    trace.record({"robot_0": info((0, 1), steps=1)})
    episode = episode_metrics(trace)
    assert episode.search_range == episode.search_range_visited == 2
    assert episode.search_range_planner == 0


def test_situation_classes():
    from dataclasses import replace

    from mrpp_bench.core.metrics import situation_class

    base = episode_metrics(two_robot_trace())
    astar = replace(base, search_range=100, mean_path_length=30.0)
    assert situation_class(False, replace(astar, search_range=10), astar) == 3
    assert situation_class(True, replace(astar, search_range=10), astar) == 4
    assert situation_class(True, replace(astar, search_range=89, mean_path_length=31.0), astar) == 1
    assert situation_class(True, replace(astar, search_range=90, mean_path_length=31.0), astar) == 2


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.lists(st.integers(-1, 1), max_size=8), st.integers(1, 6)),
        min_size=1,
        max_size=4,
    )
)
def test_soc_over_lb_divides_every_robots_cost_by_every_robots_bound(robots):
    """Robots walk along row 0 towards (0, 3) (a move of -1, 0 or +1 columns a step) and leave
    on arrival; a plain reference: a robot costs its arrival step, or its steps if it never
    arrives, and the bound sums the L* of all robots, arrived or not."""
    start = {f"robot_{k}": info((0, 0), optimal=bound) for k, (_, bound) in enumerate(robots)}
    trace = EpisodeTrace(start)
    where = {agent: 0 for agent in start}
    costs = {agent: 0 for agent in start}
    for t in range(1, 9):
        infos = {}
        for k, (moves, bound) in enumerate(robots):
            agent = f"robot_{k}"
            if where[agent] == 3 or t > len(moves):
                continue  # arrived (left), or its episode part is over
            where[agent] = min(max(where[agent] + moves[t - 1], 0), 3)
            costs[agent] = t
            reached = where[agent] == 3
            infos[agent] = info((0, where[agent]), steps=t, reached=reached, optimal=bound)
        if infos:
            trace.record(infos)
    episode = episode_metrics(trace)
    lower_bound = sum(bound for _, bound in robots)
    assert episode.sum_of_costs == sum(costs.values())
    assert episode.soc_over_lb == pytest.approx(sum(costs.values()) / lower_bound)
    assert episode.reached_fraction == sum(w == 3 for w in where.values()) / len(robots)
