"""The statistics of ``eval`` and ``report``: one place for every interval the suite prints.

- A **rate** (a column of booleans: robots home, success, plans found) gets the Wilson score
  interval, which stays inside [0, 1] and is sensible at 0% and 100%, where the normal
  approximation collapses to ``0.000 ± 0.000``.
- A **mean** gets mean ± z standard errors.
- Either can be **clustered**: the robots of one episode (or the episodes of one map) share a
  map, starts and each other's traffic, so they are not independent draws. With ``clusters``
  (one label per value) the standard error is the cluster-robust one (the sum of residuals per
  cluster, CR1 small-sample factor ``G / (G - 1)``); for a rate the Wilson interval is then
  taken over the effective sample size ``n / deff`` (``deff``: the clustered variance over the
  independent one). With one value per cluster both equal the unclustered intervals, and a
  clustered interval is never taken narrower than the independent one (a design effect below
  1, which the cluster estimate shows by chance with few clusters, is not credited).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The two-sided 95% normal quantile.
Z95 = 1.96


def wilson(successes: float, n: float, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of ``successes`` out of ``n`` (NaN, NaN when ``n`` is 0)."""
    if n <= 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(max(p * (1 - p) / n + z * z / (4 * n * n), 0.0)) / (1 + z * z / n)
    # Clamped: at 0% or 100% rounding leaves the bound a hair outside (a printed -0.0).
    return max(centre - half, 0.0), min(centre + half, 1.0)


def _clean(values: Any, clusters: Any | None) -> tuple[np.ndarray, np.ndarray | None]:
    values = np.asarray(values, dtype=float).reshape(-1)
    keep = ~np.isnan(values)
    if clusters is None:
        return values[keep], None
    labels = np.asarray(clusters, dtype=object).reshape(-1)
    if labels.shape != values.shape:
        raise ValueError(f"clusters has {labels.size} labels for {values.size} values")
    return values[keep], labels[keep]


def standard_error(values: np.ndarray, clusters: np.ndarray | None = None) -> float:
    """The standard error of the mean of ``values`` (cluster-robust with ``clusters``)."""
    n = len(values)
    if n < 2:
        return math.nan
    if clusters is None:
        return float(values.std(ddof=1) / math.sqrt(n))
    _, index = np.unique(clusters.astype(str), return_inverse=True)
    groups = int(index.max()) + 1
    if groups < 2:
        return math.nan
    sums = np.bincount(index, weights=values - values.mean(), minlength=groups)
    return float(math.sqrt(groups / (groups - 1) * float((sums**2).sum())) / n)


@dataclass(frozen=True)
class Estimate:
    """A mean with its 95% interval over ``n`` values (NaN where undefined).

    Attributes:
        mean: The mean (for a rate, the share of successes).
        half: The half-width of a mean's interval; for a rate, the larger distance from the
            mean to a bound (the Wilson interval is not symmetric).
        n: The values the mean is over (NaNs left out).
        low: The interval's lower bound.
        high: The interval's upper bound.
        rate: Whether it is a rate (Wilson interval).
    """

    mean: float
    half: float
    n: int
    low: float = math.nan
    high: float = math.nan
    rate: bool = False

    @classmethod
    def of(cls, values: Any, clusters: Any | None = None) -> Estimate:
        """Mean ± 1.96 standard errors of ``values`` (NaNs dropped)."""
        values, labels = _clean(values, clusters)
        n = len(values)
        mean = float(values.mean()) if n else math.nan
        error = standard_error(values)
        if labels is not None:
            error = max(error, standard_error(values, labels))
        half = Z95 * error
        return cls(mean, half, n, mean - half, mean + half)

    @classmethod
    def of_rate(cls, values: Any, clusters: Any | None = None) -> Estimate:
        """The share of true values with its Wilson interval (NaNs dropped)."""
        values, labels = _clean(values, clusters)
        n = len(values)
        if not n:
            return cls(math.nan, math.nan, 0, rate=True)
        mean = float(values.mean())
        effective = float(n)
        if labels is not None and 0.0 < mean < 1.0 and n > 1:
            independent = standard_error(values)
            clustered = standard_error(values, labels)
            if independent > 0 and not math.isnan(clustered):
                effective = n / max((clustered / independent) ** 2, 1.0)
        low, high = wilson(mean * effective, effective)
        return cls(mean, max(mean - low, high - mean), n, low, high, rate=True)

    def interval(self, digits: int = 3) -> str:
        """The interval alone: ``[low, high]`` for a rate, ``± half`` for a mean (``-`` where
        undefined)."""
        if self.rate:
            return (
                "-" if math.isnan(self.low) else f"[{self.low:.{digits}f}, {self.high:.{digits}f}]"
            )
        return "-" if math.isnan(self.half) else f"± {self.half:.{digits}f}"

    def text(self, digits: int = 1) -> str:
        """``mean ± half`` (a rate: ``mean [low, high]``), ``-`` when undefined."""
        if math.isnan(self.mean):
            return "-"
        if self.rate:
            return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"
        if math.isnan(self.half):
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} ± {self.half:.{digits}f}"

    def percent(self) -> str:
        """A rate in percent with its interval: ``87.8% [86.4, 89.1]``."""
        if math.isnan(self.mean):
            return "-"
        return f"{100 * self.mean:.1f}% [{100 * self.low:.1f}, {100 * self.high:.1f}]"


def _short(value: float) -> str:
    """A count-like number at most 2 decimals long: ``0``, ``20.5``, ``3.35``."""
    return f"{value:.2f}".rstrip("0").rstrip(".")


@dataclass(frozen=True)
class Tail:
    """The median, 95th percentile and max of ``n`` values (NaN where there are none): for
    heavy-tailed counts such as collisions, where most episodes have none and a few have many,
    and the mean alone hides which.

    Percentiles interpolate linearly between the closest ranks (numpy's default): the p-th of
    sorted ``v`` is ``v[i] + f * (v[i + 1] - v[i])`` with ``i + f = p / 100 * (n - 1)``.
    """

    median: float
    p95: float
    max: float
    n: int

    @classmethod
    def of(cls, values: Any) -> Tail:
        """The tail of ``values`` (NaNs dropped)."""
        values, _ = _clean(values, None)
        if not len(values):
            return cls(math.nan, math.nan, math.nan, 0)
        median, p95 = np.percentile(values, [50, 95])
        return cls(float(median), float(p95), float(values.max()), len(values))

    def text(self) -> str:
        """``median / p95 / max``, ``-`` when undefined."""
        if not self.n:
            return "-"
        return " / ".join(_short(v) for v in (self.median, self.p95, self.max))
