"""Learning from a teacher: the DQfD loss (Hester et al., AAAI 2018) and n-step targets.

``DQfDLoss`` is TorchRL's ``DQNLoss`` (its online and target parameters, so ``HardUpdate`` and
``SoftUpdate`` work on it unchanged) with the loss of DQfD over the robot rows of sampled frames:

    1-step TD + nstep_weight * n-step TD + margin_weight * J_E,
    J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E),  l = margin where a != a_E, else 0,

with ``a_E`` the teacher's action (``("robot", "expert_action")``), counted only on rows with a
label (``("robot", "labelled")``: demonstration frames, and with ``relabel`` the learner's own
frames). Every term is a mean over the robots live when acting (``("robot", "mask")``): padding
rows of finished robots never count. With prioritized replay the rows are weighted by their
importance weights, and each sampled frame's new priority is the largest absolute 1-step TD
error among its live robots (``frame_priorities``).

n-step returns come from TorchRL's ``MultiStepTransform`` over each world's trajectory
(``NStepFrames``): the reward summed over the next n steps of the world, the next observation
and the robot's ``terminated`` flag taken n steps on. A robot that arrives inside the window gets
zero reward afterwards and a ``terminated`` flag that stays True (the env's padding), so its
target stops at the arrival; a truncation ends the world's window, so the target bootstraps from
the state at the truncation with ``gamma ** steps``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import MultiStepTransform
from torchrl.objectives import DQNLoss
from torchrl.objectives.utils import distance_loss

from mrpp_bench.agents.keys import (
    ACTION,
    ACTION_VALUE,
    EXPERT,
    GROUP,  # noqa: F401  (re-exported: the group these keys live in)
    LABELLED,
    MASK,
    OBS,
    REWARD,
    STEPS,
    TERMINATED,
)

#: Where the 1-step part of an n-step frame is kept (observation, reward, flag).
ONE_STEP = "one_step"
PRIORITY_WEIGHT = "priority_weight"


def margin_loss(
    action_value: torch.Tensor, expert_action: torch.Tensor, margin: float
) -> torch.Tensor:
    """DQfD's large-margin term per row: ``max_a [Q(a) + margin * (a != a_E)] - Q(a_E)``.

    Zero when the expert's action leads every other by at least ``margin``; otherwise how far
    it falls short. Args: ``action_value [..., A]``, ``expert_action [...]`` (int64).
    """
    expert = expert_action.long().unsqueeze(-1)
    penalty = torch.full_like(action_value, float(margin)).scatter(-1, expert, 0.0)
    return (action_value + penalty).max(-1).values - action_value.gather(-1, expert).squeeze(-1)


def frame_priorities(td_error: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Each frame's priority: the largest absolute TD error among its live robots (``[B, n]``
    errors and mask; frames with no live robot get 0, the buffer adds its ``eps``)."""
    return torch.where(mask, td_error.abs(), torch.zeros_like(td_error)).amax(-1)


def masked_mean(values: torch.Tensor, mask: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Mean of ``values [B, n]`` over the True entries of ``mask``, each row of the batch
    weighted by ``weights [B]``."""
    weighted = values * mask * weights.unsqueeze(-1)
    return weighted.sum() / mask.sum().clamp_min(1)


class DQfDLoss(DQNLoss):
    """DQfD's loss on a TorchRL Q actor (see the module docstring).

    Args:
        value_network: The Q actor (Q network then ``QValueModule``), as ``DQNLoss`` takes it.
        action_space: The action spec.
        gamma: Discount.
        loss_function: ``smooth_l1`` or ``l2`` for the TD terms.
        double_dqn: Double DQN targets (online argmax, target value).
        n_step: 1, or the n of the n-step term (the frames then carry ``ONE_STEP``).
        nstep_weight: Weight of the n-step TD term (used when ``n_step > 1``).
        margin: ``l`` of the margin term.
        margin_weight: Weight of the margin term (0: none).
    """

    def __init__(
        self,
        value_network: torch.nn.Module,
        *,
        action_space,
        gamma: float,
        loss_function: str = "smooth_l1",
        double_dqn: bool = True,
        n_step: int = 1,
        nstep_weight: float = 1.0,
        margin: float = 0.8,
        margin_weight: float = 1.0,
    ) -> None:
        super().__init__(
            value_network,
            loss_function=loss_function,
            delay_value=True,
            double_dqn=double_dqn,
            action_space=action_space,
        )
        self.gamma = float(gamma)
        self.n_step = int(n_step)
        self.nstep_weight = float(nstep_weight)
        self.margin = float(margin)
        self.margin_weight = float(margin_weight)

    def _q_values(self, observation: torch.Tensor, params: TensorDictBase) -> TensorDictBase:
        td = TensorDict({OBS: observation}, batch_size=observation.shape[:1])
        with params.to_module(self.value_network, preserve_module_state=False):
            self.value_network(td)
        return td

    def _bootstrap(self, next_observation: torch.Tensor) -> torch.Tensor:
        """``V(s')`` of the target network ([B, n]), at the online argmax for Double DQN."""
        with torch.no_grad():
            target = self._q_values(next_observation, self.target_value_network_params)
            if self.double_dqn:
                online = self._q_values(next_observation, self.value_network_params.data)
                best = online.get(ACTION).unsqueeze(-1)
                return target.get(ACTION_VALUE).gather(-1, best).squeeze(-1)
            return target.get(ACTION_VALUE).max(-1).values

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        mask = tensordict.get(MASK)
        weights = tensordict.get(PRIORITY_WEIGHT, None)
        if weights is None:
            weights = torch.ones(mask.shape[0])
        weights = weights.to(torch.float32).reshape(mask.shape[0])
        q = self._q_values(tensordict.get(OBS), self.value_network_params)
        action_value = q.get(ACTION_VALUE)
        chosen = action_value.gather(-1, tensordict.get(ACTION).long().unsqueeze(-1)).squeeze(-1)

        if self.n_step > 1:
            one = tensordict.get(ONE_STEP)
            nexts = torch.cat([one.get(OBS), tensordict.get(("next", *OBS))])
            values = self._bootstrap(nexts)
            value_1, value_n = values.split(mask.shape[0])
        else:
            one = tensordict.get("next")
            value_1 = self._bootstrap(one.get(OBS))
        target_1 = one.get(REWARD).squeeze(-1) + self.gamma * value_1 * (
            ~one.get(TERMINATED).squeeze(-1)
        )
        td_1 = distance_loss(chosen, target_1, self.loss_function)
        out = {"loss_td": masked_mean(td_1, mask, weights)}
        loss = out["loss_td"]
        if self.n_step > 1:
            discount = self.gamma ** tensordict.get(STEPS).squeeze(-1).to(value_n.dtype)
            target_n = tensordict.get(("next", *REWARD)).squeeze(-1) + discount * value_n * (
                ~tensordict.get(("next", *TERMINATED)).squeeze(-1)
            )
            out["loss_nstep"] = masked_mean(
                distance_loss(chosen, target_n, self.loss_function), mask, weights
            )
            loss = loss + self.nstep_weight * out["loss_nstep"]
        if self.margin_weight:
            labelled = mask & tensordict.get(LABELLED)
            expert = tensordict.get(EXPERT)
            out["loss_margin"] = masked_mean(
                margin_loss(action_value, expert, self.margin), labelled, weights
            )
            loss = loss + self.margin_weight * out["loss_margin"]
        out["loss"] = loss
        out["td_error"] = (chosen - target_1).detach()
        return TensorDict(out, batch_size=[])


class NStepFrames:
    """n-step frames from a collector's ``[W, T]`` batches, through ``MultiStepTransform``.

    Each call returns the frames whose n-step window is complete (the transform holds the last
    ``n`` frames of every world back for the next call); ``reset()`` drops them (call it when the
    worlds are reseeded: their trajectories do not continue). The frame keeps its 1-step
    observation, reward and flag under ``ONE_STEP``, and ``STEPS`` per robot.
    """

    def __init__(self, n_step: int, gamma: float) -> None:
        self.n_step = int(n_step)
        self.gamma = float(gamma)
        self.reset()

    def reset(self) -> None:
        # Root flags end a world's window; the per-robot ones are taken n steps on.
        self._transform = MultiStepTransform(
            self.n_step,
            self.gamma,
            reward_keys=[REWARD],
            done_key="done",
            done_keys=["done", "terminated", "truncated"],
        )

    def __call__(self, batch: TensorDictBase) -> TensorDictBase | None:
        """The complete n-step frames of ``batch`` (``[W, T']``), or None while none is."""
        # A deep copy: the transform keeps the last n frames for the next call, and collectors
        # (``return_same_td=True``) overwrite their batch in place.
        batch = batch.clone()
        batch.set(
            ONE_STEP,
            TensorDict(
                {
                    OBS: batch.get(("next", *OBS)),
                    REWARD: batch.get(("next", *REWARD)),
                    TERMINATED: batch.get(("next", *TERMINATED)),
                },
                batch_size=batch.batch_size,
            ),
        )
        out = self._transform.inv(batch)
        if out is None or out.numel() == 0:
            return None
        steps = out.get("steps_to_next_obs")
        robots = out.get(MASK).shape[-1]
        out.set(STEPS, steps.reshape(*out.batch_size, 1, 1).expand(*out.batch_size, robots, 1))
        return out
