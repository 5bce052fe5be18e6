"""DQN checkpoints: a state dict plus a JSON config, read by ``torch.load(weights_only=True)``.

A checkpoint file is a dict of plain data and tensors (no pickled code): ``format``,
``config`` (the ``TrainConfig`` as JSON), ``env`` (the id, overrides and the signature of the env
it was trained on: observation shape, action set, robot count) and ``state_dict`` (the Q
network's). ``load_checkpoint`` checks the file before anything is built from it.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from mrpp_bench import __version__
from mrpp_bench.agents.config import TrainConfig, UnknownFieldsError
from mrpp_bench.core.config import OBSERVATION_ONLY
from mrpp_bench.core.files import atomic_output

FORMAT = "mrpp-bench-dqn/1"


class CheckpointError(ValueError):
    """A checkpoint is missing, damaged, of another format, or for another env."""


@dataclass(frozen=True)
class EnvSignature:
    """What a Q network's inputs and outputs depend on."""

    env_id: str
    observation_shape: tuple[int, int, int]
    action_set: str
    num_actions: int
    num_robots: int

    @classmethod
    def of(cls, env: Any, env_id: str | None = None) -> EnvSignature:
        """The signature of a ``MultiRobotGridEnv`` (or a wrapper of one)."""
        base = env.unwrapped
        agent = base.possible_agents[0]
        return cls(
            env_id=env_id or getattr(base, "env_id", None) or "?",
            observation_shape=tuple(int(v) for v in base.observation_space(agent).shape),
            action_set=base.config.action_set,
            num_actions=int(base.action_space(agent).n),
            num_robots=len(base.possible_agents),
        )

    def describe(self) -> str:
        shape = "x".join(map(str, self.observation_shape))
        return (
            f"{self.env_id} (observations {shape}, {self.action_set} actions x{self.num_actions}, "
            f"{self.num_robots} robots)"
        )

    def mismatch(self, other: EnvSignature, any_robot_count: bool = False) -> list[str]:
        """The fields (the id aside) in which ``other`` differs: a network for one cannot act
        in the other. ``any_robot_count``: the robot count does not matter (one network shared
        by the robots acts for any number of them)."""
        fields = ("observation_shape", "action_set", "num_actions")
        if not any_robot_count:
            fields += ("num_robots",)
        return [name for name in fields if getattr(self, name) != getattr(other, name)]

    def check_matches(
        self,
        other: EnvSignature,
        path: str | Path,
        fix: str = "",
        any_robot_count: bool = False,
        fix_here: str = "",
    ) -> None:
        """Raise ``CheckpointError`` naming both if the network cannot act in ``other``
        (``fix``: the flags that would make the env the checkpoint's, added to the message;
        ``fix_here``: observation options that would let it act in ``other``'s episodes, put
        first; ``any_robot_count`` as in ``mismatch``)."""
        mismatch = self.mismatch(other, any_robot_count)
        if mismatch:
            how = (
                f"play it on its own env with {fix} (or leave out --env: a dqn: checkpoint "
                "brings its env)"
                if fix
                else "make the env with the checkpoint's settings"
            )
            if fix_here:
                how = f"add {fix_here} to play it on this env's episodes, or {how}"
            raise CheckpointError(
                f"checkpoint {path} was trained on {self.describe()} but the env is "
                f"{other.describe()}: {', '.join(mismatch)} differ; use a checkpoint trained on "
                f"this env, or {how}"
            )


def set_flag(name: str, value: Any) -> str:
    """``--set NAME=VALUE`` as the command line reads it back (a string that is no Python
    literal bare, anything else as its ``repr``), shell-quoted where needed."""
    import ast
    import shlex

    text = repr(value)
    if isinstance(value, str):
        try:
            ast.literal_eval(value)
        # As the command line's reader: text literal_eval refuses in any way is a plain string.
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            text = value
    return f"--set {shlex.quote(f'{name}={text}')}"


def fix_flags(env_id: str, overrides: dict[str, Any], env: Any) -> str:
    """The command-line flags that turn ``env`` into the env ``env_id`` with ``overrides`` (a
    checkpoint's): ``--set FIELD=VALUE`` for every config field that differs, with ``--env``
    first when the ids differ."""
    import dataclasses

    from mrpp_bench.envs import make

    flag = set_flag

    base = env.unwrapped
    if getattr(base, "env_id", None) != env_id:
        return " ".join([f"--env {env_id}", *(flag(k, v) for k, v in overrides.items())])
    try:
        trained = make(env_id, **overrides).config
    except ValueError:  # the checkpoint's env cannot be made here (a map file gone, ...)
        return ""
    current = base.config
    return " ".join(
        flag(f.name, getattr(trained, f.name))
        for f in dataclasses.fields(current)
        if getattr(trained, f.name) != getattr(current, f.name)
    )


def observation_overrides(
    signature: EnvSignature, overrides: dict[str, Any], env: Any, any_robot_count: bool
) -> dict[str, Any]:
    """The checkpoint's observation options (``OBSERVATION_ONLY``, e.g. its guidance
    channels) that ``env`` lacks, if with them its network can act in ``env`` (a shared
    network with a local view plays other maps and robot counts); else ``{}``."""
    from mrpp_bench.envs.mrpp_env import MultiRobotGridEnv

    current = env.unwrapped.config
    seeing = {
        k: v for k, v in overrides.items() if k in OBSERVATION_ONLY and getattr(current, k) != v
    }
    if not seeing:
        return {}
    try:
        seen = MultiRobotGridEnv(current.replace(**seeing))
    except ValueError:
        return {}
    if signature.mismatch(EnvSignature.of(seen), any_robot_count):
        return {}
    return seeing


def observation_flags(
    signature: EnvSignature, overrides: dict[str, Any], env: Any, any_robot_count: bool
) -> str:
    """``observation_overrides`` as ``--set`` flags ("" if none)."""
    seeing = observation_overrides(signature, overrides, env, any_robot_count)
    return " ".join(set_flag(k, v) for k, v in seeing.items())


#: Seeds from ``eval_seed`` on that are kept for validation and selection (``select``).
VALIDATION_SEEDS = 1_000_000


@dataclass(frozen=True)
class SeedSplit:
    """The reset seeds a training run used, and those it left for final evaluation.

    Training worlds are reset with seeds below ``eval_seed`` (``world_seed_base`` refuses a
    config whose worlds would reach it); ``eval_seed .. eval_seed + VALIDATION_SEEDS - 1`` are
    the validation seeds (the run's evaluations, ``select``'s re-scoring); everything from
    ``held_out`` on was never played during training or selection.
    """

    training: range
    validation: range

    @property
    def held_out(self) -> int:
        """The first seed neither training nor selection used."""
        return self.validation.stop

    @classmethod
    def of(cls, config: Any) -> SeedSplit:
        """The split of a ``TrainConfig``."""
        start = config.train.eval_seed
        return cls(range(0, start), range(start, start + VALIDATION_SEEDS))

    def overlap(self, seeds: range) -> tuple[str, range] | None:
        """The first part (``"training"`` or ``"validation"``) ``seeds`` reach into, with the
        overlap, or None when all of them are held out."""
        for name, part in (("training", self.training), ("validation", self.validation)):
            low, high = max(seeds.start, part.start), min(seeds.stop, part.stop)
            if low < high:
                return name, range(low, high)
        return None


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint."""

    config: TrainConfig
    signature: EnvSignature
    env_overrides: dict[str, Any]
    state_dict: dict[str, torch.Tensor]
    meta: dict[str, Any]


def save_checkpoint(
    path: str | Path,
    config: TrainConfig,
    signature: EnvSignature,
    state_dict: dict[str, torch.Tensor],
    meta: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint atomically (a temporary file renamed into place)."""
    payload = {
        "format": FORMAT,
        "config": config.to_json(),
        "env": json.dumps(
            {
                "env_id": signature.env_id,
                "overrides": config.env,
                "observation_shape": list(signature.observation_shape),
                "action_set": signature.action_set,
                "num_actions": signature.num_actions,
                "num_robots": signature.num_robots,
            }
        ),
        "meta": json.dumps(meta or {}),
        "state_dict": {k: v.detach().cpu().clone() for k, v in state_dict.items()},
    }
    with atomic_output(path) as tmp:
        torch.save(payload, tmp)
    return Path(path)


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read a checkpoint with ``torch.load(weights_only=True)`` and check its contents.

    Raises:
        CheckpointError: for a missing, truncated or foreign file.
    """
    path = Path(path)
    if path.is_dir():
        inside = sorted(p.name for p in path.glob("*.pt"))
        hint = f" (it holds {', '.join(inside[:3])})" if inside else ""
        beside = path.with_suffix(".pt")
        example = beside if beside.is_file() else path / (inside[0] if inside else "best.pt")
        raise CheckpointError(
            f"checkpoint {path} is a folder{hint}: give the .pt file, e.g. {example}"
        )
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist (train one with mrpp-bench train)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, OSError) as err:
        # Not torch's own text: it advises weights_only=False, which would run the file's code.
        raise CheckpointError(
            f"checkpoint {path} cannot be read (truncated, or not a checkpoint: "
            f"{type(err).__name__}); give a .pt file written by mrpp-bench train, or train it "
            "again or copy it whole"
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(
            f"checkpoint {path} has format {found!r}, expected {FORMAT!r}: "
            "it was not written by this version of mrpp-bench train"
        )
    try:
        config = TrainConfig.from_json(payload["config"])
        env = json.loads(payload["env"])
        meta = json.loads(payload.get("meta", "{}"))
        signature = EnvSignature(
            env_id=env["env_id"],
            observation_shape=tuple(env["observation_shape"]),
            action_set=env["action_set"],
            num_actions=int(env["num_actions"]),
            num_robots=int(env["num_robots"]),
        )
        state_dict = payload["state_dict"]
    except UnknownFieldsError as err:  # a field added after this version
        raise CheckpointError(
            f"checkpoint {path} holds a config this version cannot read ({err}): it was "
            f"probably written by a newer mrpp-bench than {__version__}; upgrade to load it"
        ) from err
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {path} is damaged: {err}") from err
    return Checkpoint(config, signature, dict(env.get("overrides", {})), state_dict, meta)
