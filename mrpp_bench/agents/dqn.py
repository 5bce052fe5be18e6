"""DQN training from TorchRL's parts, one loop a reader can follow top to bottom.

Data: a ``BatchedGridEnv`` (N worlds of one registered id, group ``robot``; or, with
``backend = "pettingzoo"``, N ``PettingZooWrapper`` worlds in a ``SerialEnv``) feeds a
``torchrl.collectors.Collector`` whose policy is the Q network (shared by the robots or one per
robot) followed by an annealed ``EGreedyModule``. Frames (world steps) go to a
``TensorDictReplayBuffer`` over a ``LazyTensorStorage`` (the 0/1 observation images stored one
bit a cell: ``agents/replay.py``). Learning:
``DQNLoss`` (target network, optional Double DQN) with ``("robot", "terminated")`` as the
terminal flag, so an arrival ends the target and a truncation bootstraps, and the robot mask of
the acting step as loss mask, so a finished robot's padding rows never count; ``HardUpdate``
copies the online network to the target every ``target_update_interval`` updates (or, with
``target_tau > 0``, ``SoftUpdate`` moves it a little after every update).

Training runs in segments of ``eval_every`` frames. Each segment starts a fresh collector on
freshly seeded worlds (world ``i`` of segment ``k`` of run seed ``s`` is reset first with seed
``(s * 1000 + k) * num_worlds + i``), and ends with a greedy evaluation on the held-out seeds
``eval_seed ..`` and a checkpoint (with ``average_last > 1`` the evaluated network is the mean
of the online weights at the last evaluations; learning goes on from the online ones).
Because a segment depends only on what the checkpoint holds (weights, target, optimiser, replay
buffer, exploration, RNG states), ``--resume`` continues bit for bit where the last checkpoint
left off.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import pickle
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate, ValueEstimators

from mrpp_bench.agents.checkpoint import CheckpointError, EnvSignature, save_checkpoint
from mrpp_bench.agents.config import DEMO_SEGMENT, TrainConfig, TrainSettings, check_skip_padding
from mrpp_bench.agents.dqfd import (
    ONE_STEP,
    PRIORITY_WEIGHT,
    DQfDLoss,
    NStepFrames,
    frame_priorities,
)
from mrpp_bench.agents.keys import (
    ACTION,
    ACTION_VALUE,
    CHOSEN,
    DONE,
    EXPERT,
    GROUP,
    LABELLED,
    MASK,
    OBS,
    REWARD,
    STEPS,
    TERMINATED,
)
from mrpp_bench.agents.policy import DQNPolicy, build_qnet
from mrpp_bench.agents.replay import REPLAY_FORMAT, make_replay_buffer
from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.libc import c_library
from mrpp_bench.envs.registration import make
from mrpp_bench.envs.torchrl_env import BatchedGridEnv

#: What the replay buffer keeps of a frame.
STORED_KEYS = (
    OBS,
    ACTION,
    MASK,
    ("next", *OBS),
    ("next", *REWARD),
    ("next", *DONE),
    ("next", *TERMINATED),
)


def stored_keys(train: TrainSettings) -> tuple:
    """``STORED_KEYS`` plus what the run's loss reads (labels, the n-step frame's 1-step part)."""
    keys = STORED_KEYS
    if train.expert:
        keys += (EXPERT, LABELLED)
    if train.n_step > 1:
        keys += ((ONE_STEP, *OBS), (ONE_STEP, *REWARD), (ONE_STEP, *TERMINATED), STEPS)
    return keys


def uses_dqfd_loss(train: TrainSettings) -> bool:
    """Whether the run needs ``DQfDLoss`` (n-step or margin terms, or prioritized replay, whose
    priorities are its absolute TD errors); else TorchRL's ``DQNLoss``."""
    return train.n_step > 1 or train.margin_weight > 0 or train.prioritized


RESUME_FILE = "resume.pt"
CHECKPOINT_FILE = "checkpoint.pt"
#: The checkpoint with the best evaluation so far (validation seeds ``eval_seed ..``; report
#: final figures on other seeds).
BEST_FILE = "best.pt"
#: One checkpoint per evaluation, ``snapshots/frames_NNNNNNNN.pt``.
SNAPSHOT_DIR = "snapshots"
EPISODE_LOG = "episodes.csv"
EVAL_LOG = "eval.csv"


@dataclass
class TrainResult:
    """What a finished (or stopped) training run produced.

    ``wall_s`` is collection and learning time (evaluations excluded); ``robot_transitions``
    counts the transitions of robots alive when acting; ``updates`` the gradient steps.
    """

    out_dir: Path
    frames: int
    wall_s: float
    evaluations: list[dict[str, float]]
    robot_transitions: int = 0
    updates: int = 0


#: glibc ``mallopt`` parameters (malloc.h): M_TRIM_THRESHOLD, M_MMAP_THRESHOLD.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def reuse_freed_memory() -> bool:
    """Let glibc keep freed tensor memory for reuse instead of handing it back to the OS.

    Every update allocates and frees the same few-megabyte tensors (a batch of float
    observations, the activations). By default glibc serves blocks that size with ``mmap`` and
    unmaps them when freed, so each update page-faults its memory in again (3.5 million faults
    in a 3072-frame run here). With the mmap threshold at 32 MB and the trim threshold at 1 GB
    they come from the heap and stay there: 1.2-1.5x the training speed here
    (``benchmarks/RESULTS.md``). Numbers are unchanged: only where memory comes from. Does
    nothing where the C library has no ``mallopt`` (macOS, Windows, musl).

    Returns:
        Whether the settings were applied.
    """
    mallopt = getattr(c_library(), "mallopt", None)
    if mallopt is None:
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, 32 << 20)) and bool(mallopt(_M_TRIM_THRESHOLD, 1 << 30))


def make_training_env(config: TrainConfig) -> EnvBase:
    """``num_worlds`` worlds of the config's env, by the config's backend (world ``i`` is
    reseeded with ``base + i`` by ``env.set_seed(base)`` either way)."""
    train = config.train
    if train.backend == "batched":
        return BatchedGridEnv(
            config.env_id,
            num_worlds=train.num_worlds,
            seed=0,
            expert=train.expert or None,
            **config.env,
        )
    from torchrl.envs import PettingZooWrapper, SerialEnv

    def one_world() -> PettingZooWrapper:
        return PettingZooWrapper(
            make(config.env_id, **config.env),
            use_mask=True,
            categorical_actions=True,
            done_on_any=False,
        )

    return SerialEnv(train.num_worlds, one_world)


@dataclass
class Learner:
    """The TorchRL modules of one DQN."""

    qnet: torch.nn.Module
    actor: TensorDictSequential  # Q values -> greedy action
    greedy: EGreedyModule  # annealed exploration on top of the actor
    explore: TensorDictSequential  # actor + exploration: the collector's policy
    loss: DQNLoss
    target: HardUpdate | SoftUpdate
    optimiser: torch.optim.Optimizer
    schedule: torch.optim.lr_scheduler.LRScheduler | None  # stepped after a batch's updates


def make_learner(config: TrainConfig, env: EnvBase, signature: EnvSignature) -> Learner:
    """The Q actor, the exploring policy, the loss, the target updater and the optimiser."""
    train = config.train
    # Configs made in code (replace_train, dataclasses.replace) skip the file's checks.
    check_skip_padding(config.network, train, "training config")
    qnet = build_qnet(config.network, signature)
    action_spec = env.full_action_spec[ACTION]
    actor = TensorDictSequential(
        TensorDictModule(qnet, in_keys=[OBS], out_keys=[ACTION_VALUE]),
        QValueModule(
            action_value_key=ACTION_VALUE,
            out_keys=[ACTION, ACTION_VALUE, CHOSEN],
            spec=env.full_action_spec,
            action_space="categorical",
        ),
    )
    greedy = EGreedyModule(
        spec=action_spec,
        eps_init=train.eps_start,
        eps_end=train.eps_end,
        annealing_num_steps=train.eps_frames,
        action_key=ACTION,
    )
    explore = TensorDictSequential(actor, greedy)
    if uses_dqfd_loss(train):
        loss = DQfDLoss(
            actor,
            action_space=action_spec,
            gamma=train.gamma,
            loss_function=train.loss,
            double_dqn=train.double_dqn,
            n_step=train.n_step,
            nstep_weight=train.nstep_weight,
            margin=train.margin,
            margin_weight=train.margin_weight,
        )
    else:
        loss = DQNLoss(
            actor,
            loss_function=train.loss,
            delay_value=True,
            double_dqn=train.double_dqn,
            action_space=action_spec,
        )
    loss.set_keys(
        action_value=ACTION_VALUE,
        action=ACTION,
        value=CHOSEN,
        reward=REWARD,
        done=DONE,
        terminated=TERMINATED,
    )
    # The mask of the acting step: the arrival transition counts, later padding does not.
    loss.loss_mask_key = MASK
    loss.make_value_estimator(ValueEstimators.TD0, gamma=train.gamma)
    if train.target_tau:
        target = SoftUpdate(loss, tau=train.target_tau)
    else:
        target = HardUpdate(loss, value_network_update_interval=train.target_update_interval)
    params = list(loss.parameters())
    if train.optimizer == "rmsprop":
        optimiser = torch.optim.RMSprop(params, lr=train.lr, eps=train.optimizer_eps)
    else:
        optimiser = torch.optim.Adam(params, lr=train.lr, eps=train.optimizer_eps)
    schedule = None
    if train.lr_decay_frames:
        schedule = torch.optim.lr_scheduler.LinearLR(
            optimiser,
            start_factor=1.0,
            end_factor=train.lr_end / train.lr,
            total_iters=max(train.lr_decay_frames // train.frames_per_batch, 1),
        )
    return Learner(qnet, actor, greedy, explore, loss, target, optimiser, schedule)


def live_robot_rows(sample: TensorDictBase) -> TensorDictBase:
    """The robot rows of sampled frames that were live when acting, each as a frame of one
    robot: ``[B]`` frames of ``n`` robots become ``[L]`` frames of 1 (``skip_padding``).

    The loss over them equals the masked loss over the frames (its mask drops the padding
    rows) up to float rounding, for a network shared by the robots; it skips the padding rows'
    forward and backward passes.
    """
    mask = sample.get(MASK)
    return TensorDict(
        {
            GROUP: sample.get(GROUP)[mask].unsqueeze(1),
            "next": {GROUP: sample.get(("next", GROUP))[mask].unsqueeze(1)},
        },
        batch_size=[int(mask.sum())],
    )


def world_seed_base(config: TrainConfig, segment: int) -> int:
    """The reset seed of world 0 in ``segment`` (world ``i`` adds ``i``)."""
    train = config.train
    base = (train.seed * 1000 + segment) * train.num_worlds
    if base + train.num_worlds > train.eval_seed:
        raise ValueError(
            f"training seeds of segment {segment} reach the evaluation seeds {train.eval_seed}..: "
            "raise eval_seed or lower seed"
        )
    return base


def evaluate(
    config: TrainConfig, qnet: torch.nn.Module, signature: EnvSignature
) -> dict[str, float]:
    """Greedy (or ``eval_epsilon``) episodes on the held-out seeds, scored like ``eval``.

    The episodes play in lockstep (``play_seeded``), as ``mrpp-bench eval`` plays them; batched
    forward passes round differently from one episode at a time in the last float bits, so
    runs from before 0.3 (one at a time) may differ where two actions tied exactly.
    """
    from mrpp_bench.rollout import play_seeded

    train = config.train
    policy = DQNPolicy(qnet, signature, train.eval_epsilon)
    seeds = range(train.eval_seed, train.eval_seed + train.eval_episodes)
    reached = robots = 0
    ratios: list[float] = []
    successes = 0
    # All episodes in lockstep: one forward pass a step for every live robot of them all.
    make_env = functools.partial(make, config.env_id, **config.env)
    for result in play_seeded(make_env, policy, seeds, config.env_id):
        successes += int(result.episode.success)
        for row in result.robots:
            robots += 1
            if row.reached:
                reached += 1
                ratios.append(row.path_ratio)
    return {
        "reached": reached / max(robots, 1),
        "success": successes / train.eval_episodes,
        "path_ratio_arrived": float(np.mean(ratios)) if ratios else math.nan,
    }


def average_weights(states: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """The element-wise mean of state dicts of one network (the last one's non-float entries)."""
    if len(states) == 1:
        return states[0]
    return {
        key: torch.stack([state[key] for state in states]).mean(0)
        if value.is_floating_point()
        else value
        for key, value in states[-1].items()
    }


def _network_with(
    config: TrainConfig, signature: EnvSignature, state: dict[str, torch.Tensor]
) -> torch.nn.Module:
    # Building initialises weights from torch's global generator: leave it as it was, so an
    # evaluation does not change what training draws next (exploration, replay sampling).
    with torch.random.fork_rng(devices=[]):
        qnet = build_qnet(config.network, signature)
    qnet.load_state_dict(state)
    return qnet


def selection_score(scores: dict[str, float]) -> float:
    """How ``best.pt`` is chosen: the share of robots home, discounted by how far the mean path
    ratio of those robots exceeds 1 (so a policy that arrives by wandering does not win)."""
    ratio = scores["path_ratio_arrived"]
    if not math.isfinite(ratio):
        return 0.0
    return scores["reached"] / max(ratio, 1.0)


class EpisodeTracker:
    """Per-world running returns and arrivals, turned into one log row per finished episode."""

    def __init__(self, num_worlds: int, num_robots: int) -> None:
        self.returns = np.zeros((num_worlds, num_robots))
        self.reached = np.zeros((num_worlds, num_robots), dtype=bool)

    def update(self, batch: TensorDict, frames_before: int) -> list[dict[str, float]]:
        """Rows ``(frame, score, reached)`` for episodes that ended in ``batch`` ([W, T])."""
        mask = batch[MASK].numpy()
        reward = batch["next", *REWARD].squeeze(-1).numpy()
        terminated = batch["next", *TERMINATED].squeeze(-1).numpy()
        done = batch["next", "done"].squeeze(-1).numpy()
        worlds, steps = mask.shape[:2]
        rows = []
        for t in range(steps):
            live = mask[:, t]
            self.returns += np.where(live, reward[:, t], 0.0)
            self.reached |= live & terminated[:, t] & (reward[:, t] > 0)
            for w in np.flatnonzero(done[:, t]):
                rows.append(
                    {
                        "frame": frames_before + (t + 1) * worlds,
                        "score": float(self.returns[w].mean()),
                        "reached": float(self.reached[w].mean()),
                    }
                )
                self.returns[w] = 0.0
                self.reached[w] = False
        return rows


def resumable_part(config_json: str) -> str:
    """A config without the fields a resumed run may change (how long it runs)."""
    config = TrainConfig.from_json(config_json)
    return config.replace_train(total_frames=1, max_minutes=0.0).to_json()


def _differing_fields(first_json: str, second_json: str) -> list[str]:
    """The config fields (``train.lr``, ``env_id`` ...) whose values differ between two configs,
    leaving out the ones a resumed run may change."""
    first = json.loads(resumable_part(first_json))
    second = json.loads(resumable_part(second_json))
    names = []
    for key in sorted(set(first) | set(second)):
        a, b = first.get(key), second.get(key)
        if isinstance(a, dict) and isinstance(b, dict) and key != "env":
            names += [f"{key}.{k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        elif a != b:
            names.append(key)
    return names


def _rng_states() -> dict[str, Any]:
    """The global generators' states as tensors and plain values (``weights_only`` loads them)."""
    name, keys, pos, has_gauss, gauss = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": [name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, gauss],
        "python": random.getstate(),
    }


def _set_rng_states(states: dict[str, Any]) -> None:
    torch.set_rng_state(states["torch"])
    name, keys, pos, has_gauss, gauss = states["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, gauss))
    random.setstate(states["python"])


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with atomic_output(path) as tmp:
        buffer = io.StringIO()
        if rows:
            writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        tmp.write_text(buffer.getvalue())


def train(
    config: TrainConfig,
    out_dir: str | Path,
    resume: bool = False,
    on_progress: Callable[[dict[str, float]], None] | None = None,
) -> TrainResult:
    """Train a DQN as ``config`` says, writing checkpoints and logs into ``out_dir``.

    Args:
        config: The run.
        out_dir: Folder for ``checkpoint.pt`` (weights + config, what ``dqn:PATH`` loads; the
            latest evaluated network: the online one, or with ``average_last > 1`` the mean of
            the last online ones), ``best.pt`` (the best evaluation so far, see
            ``selection_score``),
            ``resume.pt`` (everything ``--resume`` needs), ``snapshots/frames_NNNNNNNN.pt``
            (the online network at every evaluation, frames zero-padded to 8 digits),
            ``episodes.csv``, ``eval.csv``.
        resume: Continue from ``out_dir/resume.pt``. Without it, ``out_dir`` must not hold
            a run already (``resume.pt`` or snapshots): that raises ``CheckpointError``.
        on_progress: Called after every batch with frames, epsilon, recent goal rate, fps.
    """
    train_cfg = config.train
    out = Path(out_dir)
    if not resume and (
        (out / RESUME_FILE).exists() or any((out / SNAPSHOT_DIR).glob("frames_*.pt"))
    ):
        # A fresh start would overwrite its logs and leave stale snapshots among the new ones.
        raise CheckpointError(
            f"{out} already holds a training run ({RESUME_FILE}, {SNAPSHOT_DIR}/): continue it "
            "with --resume, or give another --out (or delete the folder) to start again"
        )
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(train_cfg.threads)
    reuse_freed_memory()
    torch.manual_seed(train_cfg.seed)
    np.random.seed(train_cfg.seed)
    random.seed(train_cfg.seed)

    env = make_training_env(config)
    signature = EnvSignature.of(make(config.env_id, **config.env), config.env_id)
    learner = make_learner(config, env, signature)
    qnet, greedy, loss, optimiser = learner.qnet, learner.greedy, learner.loss, learner.optimiser
    image_keys = [OBS, ("next", *OBS)]
    if train_cfg.n_step > 1:
        image_keys.append((ONE_STEP, *OBS))
    buffer = make_replay_buffer(
        train_cfg.buffer_frames,
        None,  # every update asks for its own count (with demonstrations, a share)
        image_keys=image_keys,
        image_shape=signature.observation_shape,
        prioritized=(train_cfg.priority_alpha, train_cfg.priority_beta)
        if train_cfg.prioritized
        else None,
    )
    # DQfD's demonstrations: a buffer of their own, filled once and never overwritten.
    demo_buffer = None
    if train_cfg.demo_frames:
        demo_buffer = make_replay_buffer(
            train_cfg.demo_frames,
            None,
            image_keys=image_keys,
            image_shape=signature.observation_shape,
        )
    keys = stored_keys(train_cfg)
    nstep = NStepFrames(train_cfg.n_step, train_cfg.gamma) if train_cfg.n_step > 1 else None

    def replay_frames(batch: TensorDictBase, labelled: bool) -> TensorDictBase | None:
        """A collector batch ([W, T]) as the frames the buffers keep (None: none complete yet)."""
        if train_cfg.expert:
            batch.set(LABELLED, torch.full_like(batch.get(MASK), labelled))
        if nstep is not None:
            batch = nstep(batch)
            if batch is None:
                return None
        return batch.reshape(-1).select(*keys)

    def learn_once(demo_only: bool) -> None:
        """One gradient update on a sampled batch (updating the agent rows' priorities)."""
        nonlocal updates
        share = 1.0 if demo_only else train_cfg.demo_share if demo_buffer is not None else 0.0
        from_demos = round(train_cfg.batch_size * share)
        parts, agent_index = [], None
        if from_demos < train_cfg.batch_size:
            agent = buffer.sample(train_cfg.batch_size - from_demos)
            agent_index = agent.pop("index", None)
            parts.append(agent)
        if from_demos:
            demos = demo_buffer.sample(from_demos)
            demos.pop("index", None)
            if train_cfg.prioritized:  # uniform rows: importance weight 1 beside the agent's
                demos.set(PRIORITY_WEIGHT, torch.ones(demos.shape[0]))
            parts.append(demos)
        sample = parts[0] if len(parts) == 1 else torch.cat(parts)
        if train_cfg.skip_padding:
            sample = live_robot_rows(sample)
        out = loss(sample)
        optimiser.zero_grad()
        out["loss"].backward()
        if train_cfg.grad_clip:
            torch.nn.utils.clip_grad_norm_(qnet.parameters(), train_cfg.grad_clip)
        optimiser.step()
        learner.target.step()
        updates += 1
        if train_cfg.prioritized and agent_index is not None:
            rows = agent_index.shape[0]  # the agent's rows come first
            td_error, mask = out["td_error"][:rows], sample.get(MASK)[:rows]
            buffer.update_priority(agent_index, frame_priorities(td_error, mask))

    frames, segment, updates, wall_s, transitions = 0, 0, 0, 0.0, 0
    demos_done = demo_buffer is None
    best_score = -math.inf
    # The online weights at the last ``average_last`` evaluations (the evaluated mean's parts).
    recent_weights: list[dict[str, torch.Tensor]] = []
    episode_rows: list[dict[str, Any]] = []
    eval_rows: list[dict[str, Any]] = []
    if resume:
        state_path = out / RESUME_FILE
        if not state_path.is_file():
            raise CheckpointError(f"--resume: {state_path} does not exist; start without --resume")
        try:
            state = torch.load(state_path, map_location="cpu", weights_only=True)
        except (pickle.UnpicklingError, RuntimeError, EOFError, OSError) as err:
            raise CheckpointError(
                f"--resume: {state_path} cannot be read ({type(err).__name__}); it is truncated "
                "or was written by another version: start again without --resume"
            ) from err
        if state.get("replay_format") != REPLAY_FORMAT:
            raise CheckpointError(
                f"--resume: {state_path} holds its replay buffer in layout "
                f"{state.get('replay_format', 'bytes (mrpp-bench 0.3.0 and before)')!r}, this "
                f"version reads {REPLAY_FORMAT!r}; finish the run with the version that wrote it "
                "(0.3.0: observations stored as bytes) or start again without --resume"
            )
        if resumable_part(state["config"]) != resumable_part(config.to_json()):
            differ = _differing_fields(state["config"], config.to_json())
            raise CheckpointError(
                f"--resume: {state_path} was written by another config (differs in "
                f"{', '.join(differ)}); resume with the same file and seed (only total_frames "
                "and max_minutes may change) or use another --out"
            )
        loss.load_state_dict(state["loss"])
        optimiser.load_state_dict(state["optimiser"])
        if learner.schedule is not None:
            learner.schedule.load_state_dict(state["schedule"])
        greedy.load_state_dict(state["greedy"])
        if isinstance(learner.target, HardUpdate):
            learner.target.counter = state["target_counter"]
        buffer.load_state_dict(state["buffer"])
        demos_done = state.get("demos_done", True)
        if demo_buffer is not None and demos_done:
            demo_buffer.load_state_dict(state["demo_buffer"])
        frames, segment, updates = state["frames"], state["segment"], state["updates"]
        transitions = state["robot_transitions"]
        best_score = state["best_score"]
        recent_weights = state.get("recent_weights", [])  # absent before average_last
        wall_s = state["wall_s"]
        episode_rows, eval_rows = state["episode_rows"], state["eval_rows"]
        _set_rng_states(state["rng"])

    if not demos_done:
        # DQfD: teacher-driven episodes on their own seeds, then updates on them alone.
        started = time.perf_counter()
        env.set_seed(world_seed_base(config, DEMO_SEGMENT))
        teacher = TensorDictModule(
            lambda action: action.clone(), in_keys=[EXPERT], out_keys=[ACTION]
        )
        collector = Collector(
            env,
            teacher,
            frames_per_batch=train_cfg.frames_per_batch,
            total_frames=train_cfg.demo_frames,
            auto_register_policy_transforms=False,
            return_same_td=True,
            track_traj_ids=False,
        )
        if nstep is not None:
            nstep.reset()
        for batch in collector:
            flat = replay_frames(batch, labelled=True)
            if flat is not None:
                demo_buffer.extend(flat)
        collector.shutdown(close_env=False)
        for _ in range(train_cfg.pretrain_updates):
            learn_once(demo_only=True)
        demos_done = True
        wall_s += time.perf_counter() - started

    tracker = EpisodeTracker(train_cfg.num_worlds, signature.num_robots)
    while frames < train_cfg.total_frames:
        if train_cfg.max_minutes and wall_s >= train_cfg.max_minutes * 60:
            break
        started = time.perf_counter()
        # A fresh collector on freshly seeded worlds: the segment depends only on the state.
        env.set_seed(world_seed_base(config, segment))
        segment_frames = min(train_cfg.eval_every, train_cfg.total_frames - frames)
        collector = Collector(
            env,
            learner.explore,
            frames_per_batch=train_cfg.frames_per_batch,
            total_frames=segment_frames,
            auto_register_policy_transforms=False,
            # The batch is copied into the replay buffer at once: no need for a fresh clone.
            return_same_td=True,
            track_traj_ids=False,  # nothing here reads trajectory ids
        )
        tracker = EpisodeTracker(train_cfg.num_worlds, signature.num_robots)
        if nstep is not None:
            nstep.reset()  # the reseeded worlds' trajectories do not continue the last ones
        for batch in collector:
            new_rows = tracker.update(batch, frames)
            episode_rows.extend(new_rows)
            frames += batch.numel()
            transitions += int(batch[MASK].sum())
            flat = replay_frames(batch, labelled=train_cfg.relabel)
            if flat is not None:
                buffer.extend(flat)
            if frames >= train_cfg.learning_starts and len(buffer):
                for _ in range(train_cfg.updates_per_batch):
                    learn_once(demo_only=False)
                if learner.schedule is not None:
                    learner.schedule.step()
                collector.update_policy_weights_()
            greedy.step(batch.numel())
            if on_progress is not None:
                recent = episode_rows[-50:]
                elapsed = wall_s + time.perf_counter() - started
                on_progress(
                    {
                        "frames": frames,
                        "epsilon": float(greedy.eps),
                        "goal_rate": float(np.mean([r["reached"] for r in recent]))
                        if recent
                        else math.nan,
                        "fps": frames / max(elapsed, 1e-9),
                    }
                )
        collector.shutdown(close_env=False)  # the next segment steps the same worlds
        segment += 1
        wall_s += time.perf_counter() - started
        online = {key: value.detach().clone() for key, value in qnet.state_dict().items()}
        recent_weights = [*recent_weights, online][-train_cfg.average_last :]
        evaluated = average_weights(recent_weights)
        scores = evaluate(config, _network_with(config, signature, evaluated), signature)
        eval_rows.append(
            {"frame": frames, "updates": updates, "wall_s": round(wall_s, 1), **scores}
        )
        meta = {
            "frames": frames,
            "updates": updates,
            "wall_s": wall_s,
            "eval": scores,
            "averaged_evaluations": len(recent_weights),
        }
        save_checkpoint(out / CHECKPOINT_FILE, config, signature, evaluated, meta)
        # Every online network, so a run can be re-selected (or re-averaged) on more episodes.
        snapshot = out / SNAPSHOT_DIR / f"frames_{frames:08d}.pt"
        save_checkpoint(snapshot, config, signature, online, meta)
        if selection_score(scores) > best_score:
            best_score = selection_score(scores)
            save_checkpoint(out / BEST_FILE, config, signature, evaluated, meta)
        state = {
            "config": config.to_json(),
            "loss": loss.state_dict(),
            "optimiser": optimiser.state_dict(),
            "schedule": None if learner.schedule is None else learner.schedule.state_dict(),
            "greedy": greedy.state_dict(),
            # Updates since the last hard copy (soft updates keep no count).
            "target_counter": getattr(learner.target, "counter", 0),
            "buffer": buffer.state_dict(),
            "demos_done": demos_done,
            "demo_buffer": None if demo_buffer is None else demo_buffer.state_dict(),
            "replay_format": REPLAY_FORMAT,
            "frames": frames,
            "segment": segment,
            "updates": updates,
            "robot_transitions": transitions,
            "best_score": best_score,
            "recent_weights": recent_weights,
            "wall_s": wall_s,
            "episode_rows": episode_rows,
            "eval_rows": eval_rows,
            "rng": _rng_states(),
        }
        with atomic_output(out / RESUME_FILE) as tmp:
            torch.save(state, tmp)
        _write_csv(out / EPISODE_LOG, episode_rows)
        _write_csv(out / EVAL_LOG, eval_rows)
    if not env.is_closed:  # a collector that ran to its end may have closed it
        env.close()
    return TrainResult(out, frames, wall_s, eval_rows, transitions, updates)
