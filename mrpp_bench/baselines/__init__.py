"""Every method that is not learned, behind the one ``Policy`` interface of learned agents:

- single-robot planners: A* (``astar``), D* Lite (``dstar_lite``);
- multi-robot planners: prioritized planning (``prioritized``), RHCR-style windowed planning
  (``windowed``);
- MAPF solvers (``mrpp_bench.baselines.mapf``): PIBT, LaCAM, LaCAM*, pymapf's CBS, LNS, LaCAM
  and PIBT; the compiled classical-MAPF kernels (``mrpp_bench.baselines.classical``) and plan
  checks (``mrpp_bench.baselines.plans``);
- the collision shield for learned policies (``mrpp_bench.baselines.shield``);
- the DQN's teachers (``cost_to_go``, ``pibt_state``: ``mrpp_bench.baselines.teacher``).

``make_policy(name)`` builds any of them by name.
"""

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
