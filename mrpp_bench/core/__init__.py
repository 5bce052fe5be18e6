"""The grid world: maps, scenarios, step rules, rewards, metrics (numpy and numba only)."""

from __future__ import annotations

from mrpp_bench.core.config import ConfigError, EnvConfig
from mrpp_bench.core.maps import (
    GridMap,
    MapFormatError,
    ScenarioEntry,
    load_ascii_map,
    load_movingai_map,
    load_movingai_scen,
    open_map,
    random_blocks_map,
    random_density_map,
)
from mrpp_bench.core.scenario import Scenario, sample_scenario
from mrpp_bench.core.search import bfs_distances, connected_components
from mrpp_bench.core.world import COLLISION_KINDS, World

__all__ = [
    "COLLISION_KINDS",
    "ConfigError",
    "EnvConfig",
    "GridMap",
    "MapFormatError",
    "Scenario",
    "ScenarioEntry",
    "World",
    "bfs_distances",
    "connected_components",
    "load_ascii_map",
    "load_movingai_map",
    "load_movingai_scen",
    "open_map",
    "random_blocks_map",
    "random_density_map",
    "sample_scenario",
]
