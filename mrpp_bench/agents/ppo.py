"""IPPO with one policy shared by the robots, from TorchRL's parts, on ``BatchedGridEnv``.

The loop, top to bottom (``train_ppo``): a ``Collector`` steps ``num_worlds`` worlds with the
stochastic actor; ``GAE`` turns each batch's per-robot rewards and done flags into advantages
(a robot's final transition ends its return; its padding transitions after it are one-step
episodes of reward 0); ``ClipPPOLoss`` is taken per robot (``reduction="none"``) and averaged
over the robots that were live when acting (``("robot", "mask")``), so padding rows never count;
Adam steps over shuffled minibatches of frames for a few epochs; repeat.

The networks are TorchRL's multi-agent ones with ``share_params=True`` and
``centralized=False``: a ``MultiAgentConvNet`` on each robot's own image, a ``MultiAgentMLP``
head (policy logits; the critic has its own pair and one output). IPPO: every robot's value
reads only its own view.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torch.distributions import Categorical
from torchrl.collectors import Collector
from torchrl.modules import MultiAgentConvNet, MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from mrpp_bench.baselines.base import Policy
from mrpp_bench.core.observation import as_unit_float
from mrpp_bench.envs.torchrl_env import GROUP, BatchedGridEnv

OBSERVATION = (GROUP, "observation")
MASK = (GROUP, "mask")


@dataclass(frozen=True)
class PPOConfig:
    """Everything ``train_ppo`` reads.

    Attributes:
        env_id: The registered id to learn on.
        overrides: Config overrides of that id, as ``(field, value)`` pairs.
        num_worlds: Worlds stepped together.
        steps_per_batch: Steps of the worlds per collected batch.
        total_frames: Frames to collect in all; a frame is one world's step (``num_worlds``
            frames per step of the batched env, each with ``n`` robot transitions).
        epochs: Passes over each batch.
        minibatch_frames: Frames (world steps of ``n`` robots) per gradient step.
        lr: Adam's learning rate.
        gamma: Discount.
        lmbda: GAE's lambda.
        clip_epsilon: PPO's ratio clip.
        entropy_coeff: Weight of the entropy bonus.
        critic_coeff: Weight of the value loss.
        shaping: ``BatchedGridEnv``'s potential-based shaping weight (0: the id's reward).
        channels: Channels of the two 3x3 convolutions (the second of stride 2).
        hidden: Width of the MLP heads' hidden layer.
        seed: Seeds the worlds (world ``i`` with ``seed * 1000 + i``) and torch.
    """

    env_id: str = "mrpp/Random-16x16-4r-v0"
    overrides: tuple[tuple[str, Any], ...] = ()
    num_worlds: int = 8
    steps_per_batch: int = 64
    total_frames: int = 8_192
    epochs: int = 4
    minibatch_frames: int = 64
    lr: float = 1e-3
    gamma: float = 0.95
    lmbda: float = 0.9
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.01
    critic_coeff: float = 0.5
    shaping: float = 0.1
    channels: tuple[int, int] = (16, 32)
    hidden: int = 64
    seed: int = 0
    #: Progress lines: one per batch when True.
    verbose: bool = field(default=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("num_worlds", "steps_per_batch", "total_frames", "epochs"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"PPOConfig.{name}={getattr(self, name)}: give at least 1")
        if self.minibatch_frames < 1 or self.minibatch_frames > self.frames_per_batch:
            raise ValueError(
                f"PPOConfig.minibatch_frames={self.minibatch_frames}: give 1 to "
                f"{self.frames_per_batch} (num_worlds * steps_per_batch)"
            )

    @property
    def frames_per_batch(self) -> int:
        return self.num_worlds * self.steps_per_batch


def _trunk(config: PPOConfig, n: int, channels: int, outputs: int) -> nn.Module:
    """Image [*, n, C, H, W] (uint8 or float 0/1) to [*, n, outputs], parameters shared."""
    conv = MultiAgentConvNet(
        n_agents=n,
        centralized=False,
        share_params=True,
        in_features=channels,
        num_cells=list(config.channels),
        kernel_sizes=3,
        strides=[1, 2],
        paddings=1,
        activation_class=nn.ReLU,
    )
    head = MultiAgentMLP(
        n_agent_inputs=None,
        n_agent_outputs=outputs,
        n_agents=n,
        centralized=False,
        share_params=True,
        depth=1,
        num_cells=config.hidden,
        activation_class=nn.ReLU,
    )
    return nn.Sequential(_Float(), conv, head)


class _Float(nn.Module):
    """uint8 0/1 images (``BatchedGridEnv``) as float."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.float()


def make_actor_critic(
    config: PPOConfig, env: BatchedGridEnv
) -> tuple[ProbabilisticActor, TensorDictModule]:
    """The stochastic actor (``("robot", "action")`` from ``("robot", "logits")``) and critic."""
    n, channels = env.num_robots, env.obs_shape[0]
    policy = TensorDictModule(
        _trunk(config, n, channels, 5), in_keys=[OBSERVATION], out_keys=[(GROUP, "logits")]
    )
    actor = ProbabilisticActor(
        policy,
        in_keys={"logits": (GROUP, "logits")},
        out_keys=[(GROUP, "action")],
        distribution_class=Categorical,
        return_log_prob=True,
        log_prob_key=(GROUP, "sample_log_prob"),
    )
    critic = TensorDictModule(
        _trunk(config, n, channels, 1), in_keys=[OBSERVATION], out_keys=[(GROUP, "state_value")]
    )
    with torch.no_grad():  # the heads' input size is set by a first pass (lazy layers)
        probe = env.fake_tensordict()
        actor(probe)
        critic(probe)
    return actor, critic


def _loss(config: PPOConfig, actor: ProbabilisticActor, critic: TensorDictModule) -> ClipPPOLoss:
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=config.clip_epsilon,
        entropy_coeff=config.entropy_coeff,
        critic_coeff=config.critic_coeff,
        loss_critic_type="smooth_l1",
        normalize_advantage=False,
        reduction="none",
    )
    loss.set_keys(
        action=(GROUP, "action"),
        sample_log_prob=(GROUP, "sample_log_prob"),
        value=(GROUP, "state_value"),
        advantage=(GROUP, "advantage"),
        value_target=(GROUP, "value_target"),
        reward=(GROUP, "reward"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    # GAE over the loss's own keys and critic (its ``value_estimator``).
    loss.make_value_estimator(ValueEstimators.GAE, gamma=config.gamma, lmbda=config.lmbda)
    return loss


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of per-robot ``values`` (``[B, n]`` or ``[B, n, 1]``) over the True cells of
    ``mask`` (``[B, n]``): the padding rows of finished robots never count."""
    values = values.reshape(mask.shape)
    weight = mask.to(values.dtype)
    return (values * weight).sum() / weight.sum().clamp(min=1.0)


def ppo_loss(loss: ClipPPOLoss, batch: TensorDictBase) -> dict[str, torch.Tensor]:
    """The PPO objective, value loss and entropy bonus averaged over the live robots."""
    out = loss(batch)
    mask = batch.get(MASK)
    names = [key for key in out.keys() if key.startswith("loss")]  # noqa: SIM118 (TensorDict)
    terms = {key: masked_mean(out.get(key), mask) for key in names}
    terms["total"] = sum(terms.values())
    return terms


def train_ppo(config: PPOConfig) -> ProbabilisticActor:
    """Train and return the actor (use ``PPOPolicy(actor)`` to play or evaluate it)."""
    torch.manual_seed(config.seed)
    env = BatchedGridEnv(
        config.env_id,
        num_worlds=config.num_worlds,
        seed=config.seed * 1000,
        shaping=config.shaping,
        **dict(config.overrides),
    )
    actor, critic = make_actor_critic(config, env)
    loss = _loss(config, actor, critic)
    optimizer = torch.optim.Adam(loss.parameters(), lr=config.lr)
    collector = Collector(
        env,
        actor,
        frames_per_batch=config.frames_per_batch,
        total_frames=config.total_frames,
        auto_register_policy_transforms=False,
    )
    rng = np.random.default_rng(config.seed)
    for batch_index, data in enumerate(collector):
        with torch.no_grad():
            loss.value_estimator(
                data,
                params=loss.critic_network_params,
                target_params=loss.target_critic_network_params,
            )
        frames = data.reshape(-1)
        for _ in range(config.epochs):
            order = torch.from_numpy(rng.permutation(len(frames)))
            for start in range(0, len(frames), config.minibatch_frames):
                terms = ppo_loss(loss, frames[order[start : start + config.minibatch_frames]])
                optimizer.zero_grad()
                terms["total"].backward()
                nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optimizer.step()
        collector.update_policy_weights_()
        if config.verbose:
            mask = data.get(MASK)
            reward = data.get(("next", GROUP, "reward")).squeeze(-1)
            print(
                f"batch {batch_index}: reward per live robot-step {float(reward[mask].mean()):.3f}"
            )
    collector.shutdown()
    return actor


class PPOPolicy(Policy):
    """A trained PPO actor acting for every live robot of an episode (one forward pass).

    Sampled actions (``deterministic=False``) come from a ``numpy.random.Generator`` seeded
    by each episode's reset seed.

    Args:
        actor: ``train_ppo``'s actor.
        deterministic: The most likely action (default) or a sample.
    """

    name = "ppo"

    def __init__(self, actor: ProbabilisticActor, deterministic: bool = True) -> None:
        super().__init__()
        self.net = actor.module[0]  # the TensorDictModule giving the logits
        self.deterministic = deterministic
        self._rng = np.random.default_rng()

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        super().reset(env, observations, infos, seed)
        self._agents = list(env.possible_agents)
        self._rng = np.random.default_rng(seed)

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        first = next(iter(observations.values()))
        images = np.zeros((len(self._agents), *first.shape), dtype=np.float32)
        for k, agent in enumerate(self._agents):
            if agent in observations:
                images[k] = as_unit_float(observations[agent])
        with torch.no_grad():
            logits = self.net.module(torch.from_numpy(images)[None])[0]
        if self.deterministic:
            actions = logits.argmax(-1).numpy()
        else:
            probabilities = logits.softmax(-1).double().numpy()
            probabilities /= probabilities.sum(axis=-1, keepdims=True)
            actions = [self._rng.choice(len(p), p=p) for p in probabilities]
        index = {agent: k for k, agent in enumerate(self._agents)}
        return {agent: int(actions[index[agent]]) for agent in observations}
