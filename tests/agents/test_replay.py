"""The replay buffer stores 0/1 observation images one bit a cell and gives back the same bytes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from mrpp_bench.agents.replay import PackedBinaryImages, make_replay_buffer

SHAPE = (3, 5, 7)  # non-square, and 105 cells: not a multiple of 8, so the last byte is partial
KEYS = [("robot", "observation"), ("next", "robot", "observation")]


def frames(n: int, dtype: torch.dtype, seed: int) -> TensorDict:
    generator = torch.Generator().manual_seed(seed)

    def images() -> torch.Tensor:
        return (torch.rand(n, 2, *SHAPE, generator=generator) < 0.3).to(dtype)

    return TensorDict(
        {
            "robot": {"observation": images(), "action": torch.arange(n * 2).reshape(n, 2)},
            "next": {"robot": {"observation": images()}},
        },
        batch_size=[n],
    )


@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32])
def test_samples_equal_an_unpacked_buffer_under_the_same_seed(dtype):
    packed = make_replay_buffer(50, 8, KEYS, SHAPE)
    plain = TensorDictReplayBuffer(storage=LazyTensorStorage(50), batch_size=8)
    for seed in range(4):  # 80 frames into 50 slots: the oldest are overwritten
        data = frames(20, dtype, seed)
        packed.extend(data)
        plain.extend(data)
    for draw in range(5):
        torch.manual_seed(draw)
        a = packed.sample()
        torch.manual_seed(draw)
        b = plain.sample()
        for key in KEYS:
            assert a[key].dtype == torch.uint8
            assert a[key].shape == b[key].shape == (8, 2, *SHAPE)
            assert torch.equal(a[key], b[key].to(torch.uint8)), key
        assert torch.equal(a["robot", "action"], b["robot", "action"])


def test_the_storage_holds_one_bit_a_cell():
    buffer = make_replay_buffer(10, 4, KEYS, SHAPE)
    buffer.extend(frames(10, torch.uint8, 0))
    stored = buffer.storage._storage
    for key in KEYS:
        assert stored[key].dtype == torch.uint8
        assert stored[key].shape == (10, 2, 14)  # ceil(105 / 8) bytes an image


def test_state_dict_round_trip_samples_the_same():
    buffer = make_replay_buffer(30, 6, KEYS, SHAPE)
    buffer.extend(frames(25, torch.uint8, 1))
    again = make_replay_buffer(30, 6, KEYS, SHAPE)
    again.load_state_dict(buffer.state_dict())
    torch.manual_seed(3)
    a = buffer.sample()
    torch.manual_seed(3)
    b = again.sample()
    assert (a == b).all()


@pytest.mark.parametrize("value", [2, 0.5, -1])
def test_images_that_are_not_0_1_are_refused(value):
    data = frames(4, torch.float32 if isinstance(value, float) or value < 0 else torch.uint8, 2)
    data["robot", "observation"][1, 0, 2, 3, 4] = value
    buffer = make_replay_buffer(10, 2, KEYS, SHAPE)
    with pytest.raises(ValueError, match="0/1 images"):
        buffer.extend(data)


def test_images_of_another_shape_are_refused():
    transform = PackedBinaryImages(KEYS, (3, 7, 5))  # the axes swapped
    with pytest.raises(ValueError, match=r"do not end in \(3, 7, 5\)"):
        transform.inv(frames(2, torch.uint8, 0))


@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested")
def test_pettingzoo_backend_frames_are_stored_and_learned_from():
    # PettingZooWrapper gives float32 0/1 images: stored one bit a cell, sampled as uint8.
    from torchrl.collectors import Collector

    from mrpp_bench.agents.checkpoint import EnvSignature
    from mrpp_bench.agents.config import load_train_config
    from mrpp_bench.agents.dqn import OBS, STORED_KEYS, make_learner, make_training_env
    from mrpp_bench.envs.registration import make
    from tests.agents.conftest import TINY

    config = load_train_config(TINY).replace_train(backend="pettingzoo", num_worlds=2)
    env = make_training_env(config)
    signature = EnvSignature.of(make(config.env_id, **config.env), config.env_id)
    learner = make_learner(config, env, signature)
    collector = Collector(
        env,
        learner.explore,
        frames_per_batch=32,
        total_frames=32,
        auto_register_policy_transforms=False,
    )
    batch = next(iter(collector)).reshape(-1).select(*STORED_KEYS).clone()
    collector.shutdown()
    assert batch[OBS].dtype == torch.float32
    buffer = make_replay_buffer(64, 32, [OBS, ("next", *OBS)], signature.observation_shape)
    buffer.extend(batch)
    stored = buffer.storage._storage
    assert stored[OBS].shape[-1] == -(-int(np.prod(signature.observation_shape)) // 8)
    sample = buffer.sample()
    index = sample["index"]
    assert torch.equal(sample[OBS], batch[OBS][index].to(torch.uint8))
    assert torch.isfinite(learner.loss(sample)["loss"])


@settings(max_examples=20, deadline=None)
@given(
    priorities=st.lists(st.floats(0.0, 5.0), min_size=2, max_size=6),
    alpha=st.sampled_from([0.0, 0.6, 1.0]),
    beta=st.sampled_from([0.4, 1.0]),
    seed=st.integers(0, 1000),
)
def test_prioritized_weights_and_priorities_match_a_brute_force_computation(
    priorities, alpha, beta, seed
):
    """Stored priorities are ``(priority + eps) ** alpha``; a sample's importance weight is
    ``(N P(i)) ** -beta`` over the largest such weight of any frame in the buffer (recomputed
    here frame by frame), not of the frames the batch happened to draw. A frame of priority 0
    (plus the eps) is almost never drawn, so small batches mostly miss the buffer's largest
    weight."""
    torch.manual_seed(seed)
    n = len(priorities) + 1
    buffer = make_replay_buffer(16, None, [KEYS[0]], (1, 1, 1), prioritized=(alpha, beta))
    buffer.extend(TensorDict({KEYS[0]: torch.zeros(n, 1, 1, 1, 1, dtype=torch.uint8)}, [n]))
    everything = [*priorities, 0.0]
    buffer.update_priority(torch.arange(n), torch.tensor(everything, dtype=torch.float64))
    sampler = buffer._sampler
    eps = sampler.eps
    stored = [(q + eps) ** alpha for q in everything]
    assert sampler._p[:n].tolist() == pytest.approx(stored, rel=1e-9)
    total = sum(stored)
    weights = [(n * s / total) ** -beta for s in stored]
    largest = max(weights)
    for _ in range(5):
        sample = buffer.sample(2)
        for i, w in zip(sample["index"].tolist(), sample["priority_weight"].tolist(), strict=True):
            assert w == pytest.approx(weights[i] / largest, rel=1e-5)
    # A new frame gets the largest stored priority so far.
    buffer.extend(TensorDict({KEYS[0]: torch.zeros(1, 1, 1, 1, 1, dtype=torch.uint8)}, [1]))
    assert sampler._p[n].item() == pytest.approx(max([1.0, *stored]))
