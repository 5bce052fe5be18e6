"""IPPO on BatchedGridEnv: the loss counts live robots only, shaping telescopes, and the shared
policy learns on a small id within the test budget."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from mrpp_bench.agents.ppo import (
    MASK,
    PPOConfig,
    PPOPolicy,
    _loss,
    make_actor_critic,
    masked_mean,
    ppo_loss,
    train_ppo,
)
from mrpp_bench.baselines import make_policy
from mrpp_bench.envs.torchrl_env import GROUP, BatchedGridEnv
from tests.agents.held_out import robots_home

ENV_ID = "mrpp/Random-16x16-4r-v0"


def test_masked_mean_by_hand():
    values = torch.tensor([[1.0, 2.0, 30.0], [4.0, 50.0, 6.0]])
    mask = torch.tensor([[True, True, False], [True, False, True]])
    assert masked_mean(values, mask).item() == pytest.approx((1 + 2 + 4 + 6) / 4)
    assert masked_mean(values.unsqueeze(-1), mask).item() == pytest.approx(13 / 4)
    assert masked_mean(values, torch.zeros_like(mask)).item() == 0.0


def _batch(config: PPOConfig):
    env = BatchedGridEnv(ENV_ID, num_worlds=2, seed=0, max_steps=12)
    actor, critic = make_actor_critic(config, env)
    with torch.no_grad():
        data = env.rollout(10, actor).reshape(-1)
    shape = data.get(MASK).shape
    data.set((GROUP, "advantage"), torch.randn(*shape, 1))
    data.set((GROUP, "value_target"), torch.randn(*shape, 1))
    # Robots done before the step (as after an arrival): about a third of the rows.
    data.set(MASK, torch.rand(shape) > 0.35)
    return data, _loss(config, actor, critic)


def test_padding_rows_never_change_the_loss():
    torch.manual_seed(0)
    data, loss = _batch(PPOConfig())
    mask = data.get(MASK)
    assert (~mask).any() and mask.any()
    before = {k: v.item() for k, v in ppo_loss(loss, data).items()}
    junk = data.clone()
    for key in ("advantage", "value_target"):
        value = junk.get((GROUP, key))
        value[~mask] = 1e6
    after = {k: v.item() for k, v in ppo_loss(loss, junk).items()}
    assert after == pytest.approx(before)
    # ...while a live row's advantage does change it.
    junk.get((GROUP, "advantage"))[mask.nonzero()[0].tolist()] = 1e6
    assert ppo_loss(loss, junk)["loss_objective"].item() != pytest.approx(before["loss_objective"])


def test_batched_env_shaping_telescopes_per_robot():
    k = 0.1
    plain = BatchedGridEnv(ENV_ID, num_worlds=2, seed=3, max_steps=20)
    shaped = BatchedGridEnv(ENV_ID, num_worlds=2, seed=3, max_steps=20, shaping=k)
    torch.manual_seed(0)
    actions = torch.randint(0, 5, (20, 2, 4))
    gained = np.zeros((2, 4))
    plain.reset()
    shaped.reset()
    start = np.stack([[env.world.positions.copy(), env.world.goals.copy()] for env in shaped.envs])
    d0 = np.abs(start[:, 0] - start[:, 1]).sum(-1)
    for t in range(20):
        td = {GROUP: {"action": actions[t]}}
        out_plain = plain.step(plain.full_action_spec.zero().update(td))
        out_shaped = shaped.step(shaped.full_action_spec.zero().update(td))
        gained += (
            (out_shaped.get(("next", GROUP, "reward")) - out_plain.get(("next", GROUP, "reward")))
            .squeeze(-1)
            .numpy()
        )
    end = np.stack([[env.world.positions, env.world.goals] for env in shaped.envs])
    d_end = np.abs(end[:, 0] - end[:, 1]).sum(-1)
    np.testing.assert_allclose(gained, k * (d0 - d_end), atol=1e-4)
    with pytest.raises(ValueError, match="shaping"):
        BatchedGridEnv(ENV_ID, num_worlds=1, shaping=-1)
    with pytest.raises(ValueError, match="observation_dtype"):
        BatchedGridEnv(ENV_ID, num_worlds=1, observation_dtype="uint8")


def test_config_refuses_bad_values():
    with pytest.raises(ValueError, match="epochs"):
        PPOConfig(epochs=0)
    with pytest.raises(ValueError, match="minibatch_frames"):
        PPOConfig(minibatch_frames=10_000)


def test_ippo_with_shared_parameters_beats_random_on_a_small_id():
    actor = train_ppo(PPOConfig(env_id=ENV_ID, total_frames=8_192, seed=0))
    learned = robots_home(ENV_ID, PPOPolicy(actor, deterministic=False))
    random = robots_home(ENV_ID, make_policy("random"))
    assert learned > random + 0.25, (learned, random)


#: Seeds of torch's global generator, another for every call of ``_sampled_actions``.
_TORCH_SEEDS = itertools.count(100)


def _sampled_actions(policy, seed: int, steps: int = 6) -> list[dict[str, int]]:
    """The actions ``policy`` samples over the first steps of the episode of ``seed`` (torch's
    global generator reseeded differently each call: the draws must not come from it)."""
    import mrpp_bench

    torch.manual_seed(next(_TORCH_SEEDS))
    env = mrpp_bench.make(ENV_ID)
    observations, infos = env.reset(seed=0)  # one episode: only the policy's seed differs
    policy.reset(env, observations, infos, seed=seed)
    acted = []
    for _ in range(steps):
        actions = policy.act(observations, infos)
        acted.append(actions)
        observations, _, _, _, new = env.step(actions)
        infos.update(new)
        if not env.agents:
            break
    return acted


def test_sampled_actions_follow_the_episode_seed():
    torch.manual_seed(0)
    config = PPOConfig(env_id=ENV_ID)
    actor, _ = make_actor_critic(config, BatchedGridEnv(ENV_ID, num_worlds=1, seed=0))
    policy = PPOPolicy(actor, deterministic=False)
    first = _sampled_actions(policy, 5)
    assert _sampled_actions(policy, 5) == first
    assert _sampled_actions(PPOPolicy(actor, deterministic=False), 5) == first
    assert _sampled_actions(policy, 6) != first
