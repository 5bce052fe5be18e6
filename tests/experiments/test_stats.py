"""The one statistics module of eval and report: Wilson rates, means with standard errors,
clustered intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrpp_bench.experiments.stats import Estimate, standard_error, wilson

NAN = math.nan


def test_estimate_of_is_the_mean_and_1_96_standard_errors():
    values = [3.0, 5.0, 10.0, NAN, 2.0]
    e = Estimate.of(values)
    kept = [3.0, 5.0, 10.0, 2.0]
    assert e.n == 4
    assert e.mean == pytest.approx(5.0)
    assert e.half == pytest.approx(1.96 * np.std(kept, ddof=1) / 2.0)
    assert e.text(1) == f"5.0 ± {e.half:.1f}"
    one = Estimate.of([7])
    assert (one.mean, one.n) == (7.0, 1) and math.isnan(one.half) and one.text(2) == "7.00"
    empty = Estimate.of([NAN])
    assert empty.n == 0 and math.isnan(empty.mean) and empty.text() == "-"


def test_wilson_interval_matches_its_formula_and_stays_in_bounds():
    low, high = wilson(0, 20)
    assert low == pytest.approx(0.0, abs=1e-12) and high == pytest.approx(0.1611, abs=1e-4)
    low, high = wilson(20, 20)
    assert high == pytest.approx(1.0, abs=1e-12) and low == pytest.approx(0.8389, abs=1e-4)
    low, high = wilson(45, 100)
    assert (low, high) == pytest.approx((0.3561, 0.5475), abs=1e-4)
    for n in range(1, 200):  # never a hair outside [0, 1] (printed as -0.0 once)
        assert wilson(0, n)[0] >= 0.0 and wilson(n, n)[1] <= 1.0


def test_a_rate_gets_the_wilson_interval_not_a_collapsed_normal_one():
    none = Estimate.of_rate([0.0] * 20)
    assert none.mean == 0.0 and none.rate
    assert (none.low, none.high) == pytest.approx(wilson(0, 20))
    assert none.high > 0.15  # 0.000 ± 0.000 is what the normal interval would say
    assert none.text(3) == f"0.000 [0.000, {none.high:.3f}]"
    some = Estimate.of_rate([1.0, 0.0, 1.0, 1.0, NAN])
    assert some.n == 4 and (some.low, some.high) == pytest.approx(wilson(3, 4))
    assert some.percent() == f"75.0% [{100 * some.low:.1f}, {100 * some.high:.1f}]"


def test_clustered_standard_error_is_the_cluster_robust_formula():
    values = np.array([1.0, 2.0, 3.0, 10.0, 11.0, 12.0, 5.0])
    clusters = np.array(["a", "a", "a", "b", "b", "b", "c"], dtype=object)
    residuals = values - values.mean()
    sums = [residuals[:3].sum(), residuals[3:6].sum(), residuals[6:].sum()]
    want = math.sqrt(3 / 2 * sum(x * x for x in sums)) / len(values)
    assert standard_error(values, clusters) == pytest.approx(want)
    # Values alike within clusters and apart between them: clustering widens the interval.
    assert Estimate.of(values, clusters).half > Estimate.of(values).half


def test_clustering_a_rate_shrinks_its_effective_sample():
    # Ten episodes of ten robots, each episode all home or all stuck: 10 draws, not 100.
    values = np.repeat([1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0], 10)
    episodes = np.repeat(np.arange(10), 10).astype(object)
    clustered = Estimate.of_rate(values, episodes)
    independent = Estimate.of_rate(values)
    assert clustered.mean == independent.mean == 0.7
    assert clustered.high - clustered.low > 2 * (independent.high - independent.low)
    # One value per cluster: the same as no clustering.
    single = Estimate.of_rate(values[::10], np.arange(10).astype(object))
    assert (single.low, single.high) == pytest.approx(wilson(7, 10))


def test_cluster_labels_must_match_the_values():
    with pytest.raises(ValueError, match="3 labels for 2 values"):
        Estimate.of([1.0, 2.0], ["a", "b", "c"])


def test_a_clustered_interval_is_never_narrower_than_the_independent_one():
    # Each cluster holds one high and one low value: the cluster sums of the residuals cancel,
    # and the cluster-robust error alone would be 0 (a design effect of 0 for the rate).
    values = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    clusters = np.array(["a", "a", "b", "b", "c", "c", "d", "d"], dtype=object)
    assert standard_error(values, clusters) == pytest.approx(0.0)
    assert Estimate.of(values).half > 0
    assert Estimate.of(values, clusters).half == pytest.approx(Estimate.of(values).half)
    clustered, independent = Estimate.of_rate(values, clusters), Estimate.of_rate(values)
    assert (clustered.low, clustered.high) == pytest.approx((independent.low, independent.high))


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 1), st.integers(0, 4)), min_size=2, max_size=30),
)
def test_clustering_only_ever_widens_an_interval(pairs):
    values = np.array([v for v, _ in pairs], dtype=float)
    clusters = np.array([f"c{c}" for _, c in pairs], dtype=object)
    mean, mean_c = Estimate.of(values), Estimate.of(values, clusters)
    if not math.isnan(mean.half) and not math.isnan(mean_c.half):
        assert mean_c.half >= mean.half - 1e-12
    rate, rate_c = Estimate.of_rate(values), Estimate.of_rate(values, clusters)
    assert rate_c.low <= rate.low + 1e-12 and rate_c.high >= rate.high - 1e-12
