"""The Q network and the TorchRL modules around it."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from mrpp_bench.agents.checkpoint import EnvSignature
from mrpp_bench.agents.config import TrainConfig, TrainConfigError, build_config
from mrpp_bench.agents.dqn import (
    ACTION,
    ACTION_VALUE,
    MASK,
    OBS,
    STORED_KEYS,
    live_robot_rows,
    make_learner,
)
from mrpp_bench.agents.qnet import MultiRobotQNet, vmap_forward
from mrpp_bench.envs.registration import make
from mrpp_bench.envs.torchrl_env import BatchedGridEnv

pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested")


def test_shared_has_one_parameter_set_per_robot_has_one_each():
    shared = MultiRobotQNet(4, True, (6, 12, 10), 5, channels=(4, 8), hidden=(16,))
    apart = MultiRobotQNet(4, False, (6, 12, 10), 5, channels=(4, 8), hidden=(16,))
    n_shared = sum(p.numel() for p in shared.parameters())
    n_apart = sum(p.numel() for p in apart.parameters())
    assert n_apart == 4 * n_shared
    # Per-robot networks differ: the same observation gives different Q values per robot.
    x = torch.randint(0, 2, (3, 4, 6, 12, 10), dtype=torch.uint8)
    x[:, 1:] = x[:, :1]
    q_shared, q_apart = shared(x), apart(x)
    assert q_shared.shape == q_apart.shape == (3, 4, 5)
    assert torch.allclose(q_shared[:, 0], q_shared[:, 1])
    assert not torch.allclose(q_apart[:, 0], q_apart[:, 1])


def test_pool_false_keeps_every_cell_and_a_checkpoint_rebuilds_it():
    from mrpp_bench.agents.config import NetworkConfig
    from mrpp_bench.agents.policy import build_qnet

    pooled = MultiRobotQNet(2, True, (5, 11, 11), 5, channels=(4, 8), hidden=(16,))
    flat = MultiRobotQNet(2, True, (5, 11, 11), 5, channels=(4, 8), hidden=(16,), pool=False)
    # The head sees 8 channels x 11 x 11 cells without pooling, 8 x 2 x 2 with it.
    assert flat.robot_networks()[0].head[0].in_features == 8 * 11 * 11
    assert pooled.robot_networks()[0].head[0].in_features == 8 * 2 * 2
    signature = EnvSignature("x", (5, 11, 11), "absolute", 5, 2)
    rebuilt = build_qnet(NetworkConfig(channels=(4, 8), hidden=(16,), pool=False), signature)
    rebuilt.load_state_dict(flat.state_dict())  # the same shapes: the config carries the option
    x = torch.randint(0, 2, (3, 2, 5, 11, 11), dtype=torch.uint8)
    assert torch.equal(rebuilt(x), flat(x))


def test_per_robot_loop_equals_torchrls_vmap_in_values_and_gradients():
    torch.manual_seed(0)
    net = MultiRobotQNet(4, False, (6, 12, 10), 5, channels=(4, 8), hidden=(16,))
    x = torch.randint(0, 2, (8, 3, 4, 6, 12, 10), dtype=torch.uint8)  # [batch, time, robot, ...]

    def grads(forward):
        net.zero_grad()
        q = forward(x)
        q.square().sum().backward()
        return q.detach(), {k: p.grad.clone() for k, p in net.named_parameters()}

    q_loop, g_loop = grads(net)
    q_vmap, g_vmap = grads(lambda t: vmap_forward(net, t))
    assert q_loop.shape == (8, 3, 4, 5)
    assert torch.allclose(q_loop, q_vmap, atol=1e-5)
    for key, grad in g_vmap.items():
        assert grad.abs().max() > 0, key
        assert torch.allclose(g_loop[key], grad, atol=1e-4, rtol=1e-4), key


def test_bad_observation_shape_is_named():
    net = MultiRobotQNet(2, True, (5, 11, 11), 5)
    with pytest.raises(ValueError, match="observations must be"):
        net(torch.zeros(1, 2, 5, 11, 12))


def tiny_learner(share_params=True, **train):
    config = build_config(
        {
            "env_id": "mrpp/Random-16x16-4r-v0",
            "env": {"height": 6, "width": 7, "num_robots": 2, "density": 0.0, "max_steps": 10},
            "network": {"share_params": share_params, "channels": [4], "hidden": [8]},
            "train": {"num_worlds": 2, "frames_per_batch": 4, "eval_every": 4, **train},
        },
        "test",
    )
    env = BatchedGridEnv(config.env_id, num_worlds=2, seed=0, **config.env)
    signature = EnvSignature.of(make(config.env_id, **config.env))
    return config, env, make_learner(config, env, signature)


def test_target_stays_fixed_between_hard_updates_and_equals_online_after():
    _, env, learner = tiny_learner(target_update_interval=3)
    online = learner.loss.value_network_params
    target = learner.loss.target_value_network_params
    td = env.rollout(6, learner.explore, break_when_any_done=False)
    frames = td.reshape(-1)
    before = target.clone()
    for k in range(1, 7):
        learner.optimiser.zero_grad()
        learner.loss(frames)["loss"].backward()
        learner.optimiser.step()
        learner.target.step()
        if k % 3:
            assert (target == before).all(), k
            assert not (online == target).all(), k
        else:
            assert (online == target).all(), k
            before = target.clone()


def test_soft_target_moves_tau_of_the_way_to_online_after_each_update():
    tau = 0.25
    _, env, learner = tiny_learner(target_tau=tau)
    online = learner.loss.value_network_params
    target = learner.loss.target_value_network_params
    frames = env.rollout(6, learner.explore, break_when_any_done=False).reshape(-1)
    for _ in range(3):
        before = target.clone()
        learner.optimiser.zero_grad()
        learner.loss(frames)["loss"].backward()
        learner.optimiser.step()
        learner.target.step()
        expected = before.apply(lambda old, new: old + tau * (new - old), online)
        assert not (target == before).all()
        assert ((target - expected).abs() < 1e-6).all()


def test_optimiser_holds_no_target_parameters():
    _, _, learner = tiny_learner()
    in_optimiser = {id(p) for group in learner.optimiser.param_groups for p in group["params"]}
    targets = {id(p) for p in learner.loss.target_value_network_params.values(True, True)}
    online = {id(p) for p in learner.loss.value_network_params.values(True, True)}
    assert not in_optimiser & targets
    assert online <= in_optimiser


def test_masked_loss_is_the_hand_computed_loss_over_live_robots():
    """A fixed batch: robot 1 of frame 0 is padding (not alive when acting), robot 0 of frame 1
    arrives (terminated: the target is the reward), robot 1 of frame 1 is truncated (done but
    not terminated: the target bootstraps)."""
    config, env, learner = tiny_learner(loss="l2", double_dqn=False, gamma=0.9)
    torch.manual_seed(0)
    td = env.rollout(2, learner.explore, break_when_any_done=False)[0]  # world 0: [2] frames
    td[MASK] = torch.tensor([[True, False], [True, True]])
    td["next", "robot", "reward"] = torch.tensor([[[1.0], [50.0]], [[2.0], [-0.5]]])
    td["next", "robot", "terminated"] = torch.tensor([[[False], [True]], [[True], [False]]])
    td["next", "robot", "done"] = torch.tensor([[[False], [True]], [[True], [True]]])
    loss = learner.loss(td.clone())["loss"]

    actor = learner.loss.value_network
    with torch.no_grad():
        q = learner.qnet(td[OBS])
        with learner.loss.target_value_network_params.to_module(actor):
            q_next = actor(td["next"].select(OBS).clone())[ACTION_VALUE].max(-1).values
    chosen = q.gather(-1, td[ACTION].unsqueeze(-1)).squeeze(-1)
    reward = td["next", "robot", "reward"].squeeze(-1)
    terminated = td["next", "robot", "terminated"].squeeze(-1)
    target = reward + 0.9 * q_next * (~terminated)
    live = td[MASK]
    expected = ((chosen - target) ** 2)[live].mean()
    assert torch.allclose(loss, expected, atol=1e-5), (loss, expected)
    # The padding row never counts: changing its reward changes nothing.
    td["next", "robot", "reward"][0, 1] = 1e6
    assert torch.allclose(learner.loss(td.clone())["loss"], loss)
    assert isinstance(config, TrainConfig)


def test_live_rows_give_the_masked_loss_and_its_gradients():
    """skip_padding: the update on the gathered live rows is the masked update on the frames
    (loss and every gradient, up to rounding), and a padding row's content never reaches it."""
    _, env, learner = tiny_learner(loss="smooth_l1", double_dqn=True, gamma=0.9)
    torch.manual_seed(0)
    frames = env.rollout(6, learner.explore, break_when_any_done=False)
    frames = frames.reshape(-1).select(*STORED_KEYS).clone()  # as the replay buffer holds them
    mask = frames[MASK]
    mask[::3, 1] = False
    mask[1, :] = True
    assert 0 < int(mask.sum()) < mask.numel()
    params = learner.loss.value_network_params

    def loss_and_grads(batch):
        learner.optimiser.zero_grad()
        loss = learner.loss(batch)["loss"]
        loss.backward()
        return loss.detach(), {k: v.grad.clone() for k, v in params.items(True, True)}

    rows = live_robot_rows(frames)
    assert rows.batch_size == (int(mask.sum()),)
    assert rows[MASK].shape == (int(mask.sum()), 1) and rows[MASK].all()
    assert torch.equal(rows[OBS][:, 0], frames[OBS][mask])
    assert torch.equal(rows["next", *OBS][:, 0], frames["next", *OBS][mask])
    full_loss, full_grads = loss_and_grads(frames.clone())
    rows_loss, rows_grads = loss_and_grads(rows)
    assert torch.allclose(full_loss, rows_loss, atol=1e-6)
    for key, grad in full_grads.items():
        assert grad.abs().max() > 0, key
        assert torch.allclose(rows_grads[key], grad, atol=1e-6, rtol=1e-5), key
    # Garbage in a padding row (its observation and reward) changes nothing.
    frames[OBS][0, 1] = 1
    frames["next", "robot", "reward"][0, 1] = 1e6
    assert torch.equal(live_robot_rows(frames)[OBS], rows[OBS])


def test_a_shared_network_takes_any_number_of_robot_rows_a_per_robot_one_does_not():
    shared = MultiRobotQNet(4, True, (6, 12, 10), 5, channels=(4, 8), hidden=(16,))
    apart = MultiRobotQNet(4, False, (6, 12, 10), 5, channels=(4, 8), hidden=(16,))
    x = torch.randint(0, 2, (3, 4, 6, 12, 10), dtype=torch.uint8)
    # One robot row at a time gives the rows of the four-robot call.
    single = torch.cat([shared(x[:, k : k + 1]) for k in range(4)], dim=1)
    assert torch.allclose(single, shared(x), atol=1e-6)
    with pytest.raises(ValueError, match="expected 4 robots at dimension -4, got 1"):
        apart(x[:, :1])
    # Four robots or one a frame: any other count is a shape mistake, shared or not.
    with pytest.raises(ValueError, match="expected 4 or 1 robots at dimension -4, got 3"):
        shared(x[:, :3])


def test_skip_padding_with_per_robot_networks_is_refused_however_the_config_is_made():
    config, env, _ = tiny_learner()
    per_robot = dataclasses.replace(
        config.replace_train(skip_padding=True),
        network=dataclasses.replace(config.network, share_params=False),
    )
    signature = EnvSignature.of(make(per_robot.env_id, **per_robot.env))
    with pytest.raises(
        TrainConfigError, match=r"skip_padding = true needs \[network\] share_params"
    ):
        make_learner(per_robot, env, signature)


@pytest.mark.parametrize(
    ("view", "pools", "flat"),
    [
        # (H, W) of the observation: pools until the image is 1 cell wide, then stops.
        ((11, 11), 3, 32 * 1 * 1),  # 11 -> 5 -> 2 -> 1: three pools
        ((5, 5), 2, 32 * 1 * 1),  # 5 -> 2 -> 1, then the third block keeps 1x1
        ((3, 3), 1, 32 * 1 * 1),  # 3 -> 1, then no pool at all
        ((1, 1), 0, 32),  # already one cell: never pools
        ((7, 3), 1, 32 * 3 * 1),  # a non-square view stops on its narrow side
    ],
)
def test_small_views_stop_pooling_at_one_cell(view, pools, flat):
    from mrpp_bench.agents.qnet import GridQNet

    net = GridQNet((5, *view), num_actions=5, channels=(8, 16, 32), hidden=(16,))
    kinds = [type(layer).__name__ for layer in net.features]
    assert kinds.count("Conv2d") == 3 and kinds.count("MaxPool2d") == pools
    assert net.head[0].in_features == flat
    q = net(torch.zeros(4, 5, *view))
    assert q.shape == (4, 5)
