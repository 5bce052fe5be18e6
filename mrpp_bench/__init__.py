"""mrpp-bench: multi-robot path planning benchmark.

Importing the package registers every environment id in PettingZoo's parallel registry, so
``pettingzoo.make("parallel", "mrpp/PaperStatic-v0")`` works after ``import mrpp_bench``.
"""

from __future__ import annotations

from mrpp_bench.core.config import ConfigError, EnvConfig
from mrpp_bench.envs import MultiRobotGridEnv, make, register_all, registered_ids
from mrpp_bench.envs.mrpp_env import (
    COLLISION_KINDS,
    HEADING_NAMES,
    NO_COLLISION,
    OBSTACLE,
    ROBOT,
    WALL,
)

__version__ = "0.8.2"

register_all()

__all__ = [
    "COLLISION_KINDS",
    "HEADING_NAMES",
    "NO_COLLISION",
    "OBSTACLE",
    "ROBOT",
    "WALL",
    "ConfigError",
    "EnvConfig",
    "MultiRobotGridEnv",
    "__version__",
    "make",
    "registered_ids",
]
