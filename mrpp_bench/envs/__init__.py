"""PettingZoo environments, presets and their registration."""

from __future__ import annotations

from mrpp_bench.envs.mrpp_env import MultiRobotGridEnv
from mrpp_bench.envs.presets import ALL_PRESETS, Preset
from mrpp_bench.envs.registration import PRESETS, make, make_env, register_all, registered_ids

__all__ = [
    "ALL_PRESETS",
    "PRESETS",
    "MultiRobotGridEnv",
    "Preset",
    "make",
    "make_env",
    "register_all",
    "registered_ids",
]
