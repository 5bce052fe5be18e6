"""Training configurations: frozen dataclasses, read from TOML files with ``tomllib``.

A file has a top-level ``env_id`` (and optional ``[env]`` overrides), a ``[network]`` table and a
``[train]`` table; ``recipe`` in ``[train]`` picks the defaults of the other training fields
(``paper`` or ``tuned``), and any field given in the file replaces the recipe's. Unknown fields
and bad values fail before any work starts, naming the field and the file.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class TrainConfigError(ValueError):
    """A training configuration (file or value) is invalid."""


class UnknownFieldsError(TrainConfigError):
    """A configuration names fields this version does not have (a typo, or a newer version's)."""


@dataclass(frozen=True)
class NetworkConfig:
    """The Q network (``mrpp_bench.agents.qnet.MultiRobotQNet``).

    Attributes:
        share_params: One network for every robot (the study's shared Q) or one per robot.
        channels: Output channels of the 3x3 convolution blocks (each followed by 2x2 pooling).
        hidden: Widths of the fully connected layers before the Q head.
        pool: The 2x2 pooling after each block; false: none (for small local views, where
            pooling blurs which neighbour of the robot holds what; several times the cost).
    """

    share_params: bool = True
    channels: tuple[int, ...] = (8, 16, 32)
    hidden: tuple[int, ...] = (128,)
    pool: bool = True


@dataclass(frozen=True)
class TrainSettings:
    """How the DQN learns. Frames are world steps (each holds one transition per live robot).

    Attributes:
        recipe: ``paper`` (the study: squared loss, RMSprop lr 2.5e-4, 1-step targets, no
            Double DQN), ``tuned`` (Huber loss, Adam lr 1e-3, Double DQN) or ``demo``
            (``tuned`` learning from the ``cost_to_go`` teacher as DQfD does: the fields from
            ``n_step`` to ``margin_weight`` below, see ``RECIPES``).
        backend: ``batched`` (``BatchedGridEnv``, the fast path) or ``pettingzoo`` (the
            registered env through ``torchrl.envs.PettingZooWrapper``, ``num_worlds`` of them in
            a ``SerialEnv``: the interoperable path, same learner).
        seed: Seeds the networks, exploration, replay sampling and the training worlds.
        total_frames: Frames to collect in all.
        num_worlds: Worlds stepped together by ``BatchedGridEnv``.
        frames_per_batch: Frames per collector batch (a multiple of ``num_worlds``).
        updates_per_batch: Gradient updates after each batch.
        batch_size: Frames per update (each contributes one sample per robot alive when acting).
        skip_padding: Run an update's forward and backward passes on the robot rows that were
            live when acting only, gathered from the sampled frames (shared network only). The
            loss is the same (the loss mask drops padding rows either way), up to float
            rounding; the update costs about the live share of the full one (late in training
            half or more of the rows are finished robots' padding). Off by default: it changes
            the rounding, so a run with it follows another trajectory than one without.
        buffer_frames: Replay capacity in frames (the 0/1 observation images stored one bit
            a cell: about 6.2 KB a frame on the Paper ids, allocated whole at the start).
        learning_starts: Frames collected before the first update.
        gamma: Discount.
        lr: Learning rate (at the start, when it decays).
        lr_decay_frames: Frames of learning (counted from ``learning_starts``) over which the
            learning rate falls linearly from ``lr`` to ``lr_end``
            (``torch.optim.lr_scheduler.LinearLR``, stepped after each batch's updates); 0
            keeps ``lr`` throughout.
        lr_end: The learning rate after the decay (only with ``lr_decay_frames > 0``).
        optimizer: ``rmsprop`` or ``adam``.
        optimizer_eps: The optimiser's ``eps`` (added to the root of its running mean of
            squared gradients; torch's default 1e-8. Rainbow and Dopamine use 1.5e-4 with Adam
            for DQN: weights whose gradients are tiny then take smaller steps).
        loss: ``l2`` (squared, the study) or ``smooth_l1`` (Huber).
        double_dqn: Double DQN targets.
        target_update_interval: Updates between hard copies of the online network to the target
            (``HardUpdate``; unused when ``target_tau > 0``).
        target_tau: 0 for hard copies; above 0, the target moves ``target_tau`` of the way to
            the online network after every update instead (Polyak averaging, TorchRL's
            ``SoftUpdate``).
        eps_start: Exploration at the start.
        eps_end: Exploration after annealing.
        eps_frames: Frames over which epsilon anneals linearly.
        grad_clip: Gradient norm clip (0 for none).
        eval_every: Frames between greedy evaluations (and checkpoints).
        eval_episodes: Episodes per evaluation, on seeds ``eval_seed ..``, never used in training.
        eval_seed: First evaluation seed.
        eval_epsilon: Exploration during evaluation (0 greedy; 0.05 the Atari protocol).
        average_last: The network evaluated (and written to ``checkpoint.pt`` and ``best.pt``)
            is the mean of the online network's weights at the last ``average_last``
            evaluations, this one included (weight averaging over snapshots, as in stochastic
            weight averaging: a smoother policy than any one of them); 1 evaluates the online
            network itself. Learning is the same either way.
        n_step: 1 for 1-step TD targets; above 1, the loss adds an n-step TD term (the reward of
            the next ``n_step`` world steps, discounted, then the target network's value; from
            TorchRL's ``MultiStepTransform``, ``agents/dqfd.py``), weighted ``nstep_weight``.
        nstep_weight: Weight of the n-step term.
        prioritized: Prioritized replay (``agents/replay.py``'s ``ProportionalSampler`` in a
            TorchRL ``TensorDictReplayBuffer``; TorchRL's own prioritized sampler needs its
            compiled extension, which does not load with torch 2.13's CPU build): frames are
            sampled in proportion to ``priority ** priority_alpha``, a frame's priority the
            largest absolute 1-step TD error of its live robots at its last sampling (new frames
            get the largest so far), and the loss weights rows by importance weights with
            exponent ``priority_beta``.
        priority_alpha: How strongly priorities skew sampling (0: uniform).
        priority_beta: Importance-weight exponent (1: full correction).
        expert: ``""`` (none), ``"cost_to_go"`` or ``"pibt_state"``: the teacher whose action
            labels the frames (``mrpp_bench.baselines.teacher``; batched backend only).
        demo_frames: Frames of teacher-driven episodes collected before learning starts (on
            their own seeds), kept for the whole run in a replay buffer of their own (DQfD's
            demonstrations). Counted apart from ``total_frames``; their time counts in the
            run's wall time.
        pretrain_updates: Updates on the demonstrations alone before the learner first acts
            (DQfD's pre-training).
        demo_share: Share of every later batch drawn from the demonstrations.
        relabel: Label the learner's own frames with the teacher's action in the exact state
            it acted from (DAgger), so the margin term counts on them too.
        margin: ``l`` of the margin term (the lead the teacher's action must have).
        margin_weight: Weight of DQfD's large-margin term on labelled rows (0: none).
        threads: torch CPU threads (1 is fastest on a busy 2-core machine).
        max_minutes: Training-time budget (evaluations excluded); training stops at the first
            evaluation past it (0: none).
    """

    recipe: str = "tuned"
    backend: str = "batched"
    seed: int = 0
    total_frames: int = 200_000
    num_worlds: int = 16
    frames_per_batch: int = 64
    updates_per_batch: int = 2
    batch_size: int = 32
    skip_padding: bool = False
    buffer_frames: int = 20_000
    learning_starts: int = 2_000
    gamma: float = 0.99
    lr: float = 1e-3
    lr_decay_frames: int = 0
    lr_end: float = 0.0
    optimizer: str = "adam"
    optimizer_eps: float = 1e-8
    loss: str = "smooth_l1"
    double_dqn: bool = True
    target_update_interval: int = 500
    target_tau: float = 0.0
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_frames: int = 100_000
    grad_clip: float = 10.0
    eval_every: int = 20_032
    eval_episodes: int = 40
    eval_seed: int = 1_000_000
    eval_epsilon: float = 0.0
    average_last: int = 1
    n_step: int = 1
    nstep_weight: float = 1.0
    prioritized: bool = False
    priority_alpha: float = 0.6
    priority_beta: float = 0.4
    expert: str = ""
    demo_frames: int = 0
    pretrain_updates: int = 0
    demo_share: float = 0.0
    relabel: bool = False
    margin: float = 0.8
    margin_weight: float = 0.0
    threads: int = 1
    max_minutes: float = 0.0


#: The segment number whose world seeds the demonstrations use (far above any training segment:
#: a config with demonstrations must have fewer segments).
DEMO_SEGMENT = 900

#: What each recipe changes from the ``TrainSettings`` defaults.
RECIPES: dict[str, dict[str, Any]] = {
    "paper": {
        "optimizer": "rmsprop",
        "lr": 2.5e-4,
        "loss": "l2",
        "double_dqn": False,
        "grad_clip": 0.0,
    },
    "tuned": {},
    # DQfD from the cost_to_go teacher: demonstrations, pre-training and the margin term,
    # with the learner's own states labelled too (DAgger). n-step targets with prioritized
    # replay are off: together they cost 10-40 points of greedy success on PaperStatic at
    # 10k-40k frames (experiments/results/training_archive/README.md, "Probes").
    "demo": {
        "expert": "cost_to_go",
        "demo_frames": 16_000,
        "pretrain_updates": 3_000,
        "demo_share": 0.25,
        "relabel": True,
        "margin_weight": 5.0,
    },
}

_CHOICES = {
    "recipe": tuple(RECIPES),
    "backend": ("batched", "pettingzoo"),
    "optimizer": ("rmsprop", "adam"),
    "loss": ("l2", "smooth_l1"),
    "expert": ("", "cost_to_go", "pibt_state"),
}


@dataclass(frozen=True)
class TrainConfig:
    """A whole training run: the env, the network and the learner."""

    env_id: str = "mrpp/PaperStatic-v0"
    env: dict[str, Any] = field(default_factory=dict)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    train: TrainSettings = field(default_factory=TrainSettings)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> TrainConfig:
        data = json.loads(text)
        return build_config(data, "checkpoint config")

    def replace_train(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, train=dataclasses.replace(self.train, **changes))


def _check_fields(table: dict[str, Any], cls: type, where: str) -> None:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - names)
    if unknown:
        raise UnknownFieldsError(
            f"{where}: unknown field(s) {unknown}; valid fields are {sorted(names)}"
        )


def _typed(value: Any, default: Any, name: str, where: str) -> Any:
    """``value`` converted to the type of ``default``, or a TrainConfigError naming ``name``."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise TrainConfigError(f"{where}: {name} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise TrainConfigError(f"{where}: {name} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TrainConfigError(f"{where}: {name} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in value
        ):
            raise TrainConfigError(
                f"{where}: {name} must be a list of positive integers, got {value!r}"
            )
        return tuple(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise TrainConfigError(f"{where}: {name} must be a string, got {value!r}")
        return value
    return value


def build_config(data: dict[str, Any], where: str) -> TrainConfig:
    """A ``TrainConfig`` from a parsed TOML/JSON mapping, validated."""
    _check_fields(data, TrainConfig, where)
    env_id = data.get("env_id", TrainConfig.env_id)
    if not isinstance(env_id, str):
        raise TrainConfigError(f"{where}: env_id must be a string, got {env_id!r}")
    env = data.get("env", {})
    if not isinstance(env, dict):
        raise TrainConfigError(f"{where}: [env] must be a table of config overrides")
    network_table = data.get("network", {})
    train_table = data.get("train", {})
    for name, table in (("network", network_table), ("train", train_table)):
        if not isinstance(table, dict):
            raise TrainConfigError(f"{where}: [{name}] must be a table")
    _check_fields(network_table, NetworkConfig, f"{where} [network]")
    _check_fields(train_table, TrainSettings, f"{where} [train]")
    recipe = train_table.get("recipe", TrainSettings.recipe)
    if recipe not in RECIPES:
        raise TrainConfigError(
            f"{where} [train]: recipe={recipe!r} is not valid; choose one of {sorted(RECIPES)}"
        )
    defaults = dataclasses.replace(TrainSettings(), recipe=recipe, **RECIPES[recipe])
    network_defaults = NetworkConfig()
    network = NetworkConfig(
        **{
            k: _typed(v, getattr(network_defaults, k), k, f"{where} [network]")
            for k, v in network_table.items()
        }
    )
    train = dataclasses.replace(
        defaults,
        **{
            k: _typed(v, getattr(defaults, k), k, f"{where} [train]")
            for k, v in train_table.items()
        },
    )
    _validate(train, f"{where} [train]")
    check_skip_padding(network, train, where)
    return TrainConfig(env_id=env_id, env=dict(env), network=network, train=train)


def check_skip_padding(network: NetworkConfig, train: TrainSettings, where: str) -> None:
    """``skip_padding`` needs a shared network (also checked where configs are built in code)."""
    if train.skip_padding and not network.share_params:
        raise TrainConfigError(
            f"{where} [train]: skip_padding = true needs [network] share_params = true (rows of "
            "different robots are gathered into one batch for the one shared network); remove "
            "skip_padding for per-robot networks"
        )


def _validate(train: TrainSettings, where: str) -> None:
    for name, choices in _CHOICES.items():
        if getattr(train, name) not in choices:
            raise TrainConfigError(
                f"{where}: {name}={getattr(train, name)!r} is not valid; choose one of {choices}"
            )
    positive = (
        "total_frames",
        "num_worlds",
        "frames_per_batch",
        "batch_size",
        "buffer_frames",
        "target_update_interval",
        "eps_frames",
        "eval_every",
        "eval_episodes",
        "threads",
        "average_last",
    )
    for name in positive:
        if getattr(train, name) < 1:
            raise TrainConfigError(f"{where}: {name} must be >= 1, got {getattr(train, name)}")
    for name in ("updates_per_batch", "learning_starts", "seed", "eval_seed", "lr_decay_frames"):
        if getattr(train, name) < 0:
            raise TrainConfigError(f"{where}: {name} must be >= 0, got {getattr(train, name)}")
    if train.frames_per_batch % train.num_worlds:
        raise TrainConfigError(
            f"{where}: frames_per_batch={train.frames_per_batch} must be a multiple of "
            f"num_worlds={train.num_worlds}"
        )
    if train.eval_every % train.frames_per_batch:
        raise TrainConfigError(
            f"{where}: eval_every={train.eval_every} must be a multiple of "
            f"frames_per_batch={train.frames_per_batch} (checkpoints fall on batch ends)"
        )
    if not 0.0 < train.gamma <= 1.0:
        raise TrainConfigError(f"{where}: gamma must be in (0, 1], got {train.gamma}")
    if train.lr <= 0:
        raise TrainConfigError(f"{where}: lr must be > 0, got {train.lr}")
    if train.optimizer_eps <= 0:
        raise TrainConfigError(f"{where}: optimizer_eps must be > 0, got {train.optimizer_eps}")
    if train.lr_decay_frames and not 0.0 < train.lr_end <= train.lr:
        raise TrainConfigError(
            f"{where}: lr_end must be in (0, lr={train.lr}] when lr_decay_frames > 0, got "
            f"{train.lr_end}"
        )
    if train.lr_end and not train.lr_decay_frames:
        raise TrainConfigError(
            f"{where}: lr_end={train.lr_end} needs lr_decay_frames > 0 (the frames over which "
            "the learning rate falls to it)"
        )
    for name in ("eps_start", "eps_end", "eval_epsilon"):
        if not 0.0 <= getattr(train, name) <= 1.0:
            raise TrainConfigError(f"{where}: {name} must be in [0, 1], got {getattr(train, name)}")
    if not 0.0 <= train.target_tau < 1.0:
        raise TrainConfigError(
            f"{where}: target_tau must be in [0, 1) (0: hard copies every "
            f"target_update_interval updates), got {train.target_tau}"
        )
    for name in ("n_step", "pretrain_updates", "demo_frames"):
        if getattr(train, name) < (1 if name == "n_step" else 0):
            raise TrainConfigError(
                f"{where}: {name} must be >= {int(name == 'n_step')}, got {getattr(train, name)}"
            )
    for name in ("priority_alpha", "priority_beta"):
        if not 0.0 <= getattr(train, name) <= 1.0:
            raise TrainConfigError(f"{where}: {name} must be in [0, 1], got {getattr(train, name)}")
    if not 0.0 <= train.demo_share < 1.0:
        raise TrainConfigError(
            f"{where}: demo_share must be in [0, 1) (the rest of a batch is the learner's own "
            f"frames), got {train.demo_share}"
        )
    steps_per_batch = train.frames_per_batch // train.num_worlds  # both checked >= 1 above
    if train.n_step > 1 and train.n_step >= steps_per_batch:
        raise TrainConfigError(
            f"{where}: n_step={train.n_step} must be below the steps per world of a batch "
            f"(frames_per_batch / num_worlds = {steps_per_batch}): raise frames_per_batch or "
            "lower n_step"
        )
    if train.relabel and not train.margin_weight:
        raise TrainConfigError(
            f"{where}: relabel = true labels the learner's frames for the margin term, which "
            "margin_weight = 0 switches off: set margin_weight > 0 or drop relabel"
        )
    if train.demo_frames and not (train.pretrain_updates or train.demo_share):
        raise TrainConfigError(
            f"{where}: demo_frames = {train.demo_frames} are collected but never learned from: "
            "set pretrain_updates > 0 or demo_share > 0"
        )
    if train.demo_frames and train.total_frames > (DEMO_SEGMENT - 1) * train.eval_every:
        raise TrainConfigError(
            f"{where}: total_frames={train.total_frames} needs {DEMO_SEGMENT} or more segments "
            f"of eval_every={train.eval_every}, whose seeds would reach the demonstrations': "
            "raise eval_every"
        )
    if train.margin < 0 or train.margin_weight < 0 or train.nstep_weight < 0:
        raise TrainConfigError(f"{where}: margin, margin_weight and nstep_weight must be >= 0")
    needs_expert = [
        name
        for name, on in (
            ("demo_frames", train.demo_frames > 0),
            ("relabel", train.relabel),
            ("margin_weight", train.margin_weight > 0),
        )
        if on
    ]
    if needs_expert and not train.expert:
        raise TrainConfigError(
            f'{where}: {", ".join(needs_expert)} need(s) a teacher: set expert = "cost_to_go" '
            'or "pibt_state" (or recipe = "demo")'
        )
    if train.expert and train.backend != "batched":
        raise TrainConfigError(
            f"{where}: expert = {train.expert!r} labels states in BatchedGridEnv: use backend = "
            '"batched" (or drop expert)'
        )
    if (train.demo_share or train.pretrain_updates) and not train.demo_frames:
        raise TrainConfigError(
            f"{where}: demo_share and pretrain_updates draw on demonstrations: set demo_frames > 0"
        )
    if train.demo_frames and train.demo_frames % train.frames_per_batch:
        raise TrainConfigError(
            f"{where}: demo_frames={train.demo_frames} must be a multiple of frames_per_batch="
            f"{train.frames_per_batch}"
        )
    if train.skip_padding and (train.n_step > 1 or train.expert or train.prioritized):
        raise TrainConfigError(
            f"{where}: skip_padding works with the plain 1-step loss only; drop it with "
            "n_step > 1, prioritized or expert"
        )
    if train.grad_clip < 0 or train.max_minutes < 0:
        raise TrainConfigError(f"{where}: grad_clip and max_minutes must be >= 0")


def load_train_config(path: str | Path) -> TrainConfig:
    """Read and validate a training TOML file.

    Raises:
        TrainConfigError: for a missing or unreadable file, TOML syntax errors (with the line),
            unknown fields and bad values (naming the field).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise TrainConfigError(f"training config {path} does not exist") from err
    except (OSError, UnicodeDecodeError) as err:
        raise TrainConfigError(f"cannot read training config {path}: {err}") from err
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise TrainConfigError(f"{path}: not valid TOML: {err}") from err
    return build_config(data, str(path))
