"""Registration of the presets in PettingZoo's own registry, and ``make``."""

from __future__ import annotations

import difflib
from typing import Any

import pettingzoo

from mrpp_bench.core.config import ConfigError
from mrpp_bench.envs.mrpp_env import MultiRobotGridEnv
from mrpp_bench.envs.presets import ALL_PRESETS, Preset

PRESETS: dict[str, Preset] = {preset.env_id: preset for preset in ALL_PRESETS}

#: Retired ids and the id that replaced each (a changed rule bumps the version).
RETIRED_IDS: dict[str, str] = {}


def make_env(env_id: str, render_mode: str | None = None, **overrides: Any) -> MultiRobotGridEnv:
    """Entry point of every registered id: build the preset's config with ``overrides``."""
    check_env_id(env_id)
    env = MultiRobotGridEnv(PRESETS[env_id].build(**overrides), render_mode=render_mode)
    env.env_id = env_id
    return env


def check_env_id(env_id: str) -> None:
    """Raise ``ConfigError`` naming the closest ids if ``env_id`` is not an mrpp-bench id.

    Raises:
        ConfigError: for an unknown id (with up to three close ones) or a retired one.
    """
    if env_id in RETIRED_IDS:
        raise ConfigError(
            f"{env_id} was retired because its rules changed: use {RETIRED_IDS[env_id]}"
        )
    if env_id in PRESETS:
        return
    by_lower = {known.lower(): known for known in PRESETS}
    close = difflib.get_close_matches(str(env_id).lower(), list(by_lower), n=3, cutoff=0.6)
    if close:
        hint = f"the closest ids are {', '.join(by_lower[c] for c in close)} (`mrpp-bench envs`"
        hint += " lists all)"
    else:
        hint = "`mrpp-bench envs` lists the ids"
    raise ConfigError(f"unknown env id {env_id!r}; {hint}")


def make(env_id: str, **overrides: Any) -> MultiRobotGridEnv:
    """Make a registered env: ``make("mrpp/PaperStatic-v0", num_robots=8)``.

    A thin alias of ``pettingzoo.make("parallel", env_id, **overrides)``, except that an id
    in no registry fails with mrpp-bench's own message, naming the closest ids.

    Raises:
        ConfigError: for an unknown or retired id and for bad overrides.
    """
    if env_id not in pettingzoo.parallel_registry:
        check_env_id(env_id)
    return pettingzoo.make("parallel", env_id, **overrides)


def registered_ids() -> list[str]:
    """All mrpp-bench ids in PettingZoo's parallel registry, in preset order."""
    return [env_id for env_id in PRESETS if env_id in pettingzoo.parallel_registry]


def register_all() -> None:
    """Register every preset (idempotent: ids already registered are left alone)."""
    for env_id in (*PRESETS, *RETIRED_IDS):
        if env_id not in pettingzoo.parallel_registry:
            pettingzoo.register(
                "parallel",
                env_id,
                entry_point="mrpp_bench.envs.registration:make_env",
                kwargs={"env_id": env_id},
            )
