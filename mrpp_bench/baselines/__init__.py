"""Classical baselines: A*, D* Lite, prioritized planning, and their policies."""

from __future__ import annotations

from mrpp_bench.baselines.base import PlannerStats, Policy
from mrpp_bench.baselines.dstar_lite import DStarLite
from mrpp_bench.baselines.policies import (
    POLICIES,
    AStarPolicy,
    DStarLitePolicy,
    PrioritizedPolicy,
    RandomPolicy,
    make_policy,
)
from mrpp_bench.baselines.prioritized import PrioritizedResult, prioritized_plan
from mrpp_bench.baselines.search import SearchResult, astar

__all__ = [
    "POLICIES",
    "AStarPolicy",
    "DStarLite",
    "DStarLitePolicy",
    "PlannerStats",
    "Policy",
    "PrioritizedPolicy",
    "PrioritizedResult",
    "RandomPolicy",
    "SearchResult",
    "astar",
    "make_policy",
    "prioritized_plan",
]
