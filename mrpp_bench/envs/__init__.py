"""PettingZoo environments, presets and their registration.

``BatchedGridEnv`` (TorchRL, the ``learn`` extra) is imported on first access, so that
``import mrpp_bench`` does not import torch.
"""

from __future__ import annotations

from typing import Any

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

#: Names served lazily by ``__getattr__`` (they import torch): name -> module.
_LAZY = {"BatchedGridEnv": "mrpp_bench.envs.torchrl_env"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
