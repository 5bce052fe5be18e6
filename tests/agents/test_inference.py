"""The first-layer cache (mrpp_bench/agents/inference.py) against the plain forward pass."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from mrpp_bench.agents.inference import FirstLayerCache
from mrpp_bench.agents.policy import DQNPolicy
from mrpp_bench.agents.qnet import GridQNet
from mrpp_bench.experiments.sweep import Chunk, run_chunk

ROOT = Path(__file__).resolve().parents[2]


def _net(shape=(10, 8, 12), channels=(8, 16, 32), seed=0) -> GridQNet:
    torch.manual_seed(seed)
    net = GridQNet(shape, 5, channels, (32,)).eval()
    # Larger weights than the default init: Q values that differ in more than rounding.
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(3.0)
    return net.to(memory_format=torch.channels_last)


def _plain(net: GridQNet, obs: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return net(torch.from_numpy(obs)).numpy()


def _observations(rng, rows, shape=(10, 8, 12), dense=(0, 6, 7, 8, 9)) -> np.ndarray:
    obs = np.zeros((rows, *shape), dtype=np.uint8)
    for c in range(shape[0]):
        p = 0.4 if c in dense else 0.03
        obs[:, c] = rng.random((rows, *shape[1:])) < p
    return obs


def test_q_values_equal_the_whole_network_as_fixed_and_moving_channels_change():
    rng = np.random.default_rng(1)
    net = _net()
    cache = FirstLayerCache(net, (0, 6, 7, 8, 9), slots=6)
    obs = _observations(rng, 6)
    slots = np.arange(6)
    for step in range(12):
        # Moving channels change every step; a fixed channel of one slot now and then (a new
        # episode, a new goal): its cached part must be recomputed, never reused.
        obs[:, 1:6] = rng.random((6, 5, 8, 12)) < 0.05
        if step % 3 == 2:
            obs[step % 6, 7] = rng.random((8, 12)) < 0.4
        live = rng.random(6) < 0.8
        got = cache.q_values(obs[live], slots[live])
        want = _plain(net, obs[live])
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)
        assert (got.argmax(axis=1) == want.argmax(axis=1)).all()


def test_a_slot_whose_fixed_channels_change_is_recomputed():
    rng = np.random.default_rng(2)
    net = _net()
    cache = FirstLayerCache(net, (0,), slots=2)
    obs = _observations(rng, 2)
    cache.q_values(obs, np.arange(2))
    obs[1, 0, 3, 5] ^= 1  # one static cell of slot 1 flips
    obs[0, 0, 0, 0] ^= 1  # and the very first byte of slot 0
    got = cache.q_values(obs, np.arange(2))
    np.testing.assert_allclose(got, _plain(net, obs), rtol=1e-5, atol=1e-4)


def test_rows_may_come_in_any_order_and_any_subset_of_slots():
    rng = np.random.default_rng(3)
    net = _net()
    cache = FirstLayerCache(net, (0, 6, 7, 8, 9), slots=5)
    obs = _observations(rng, 5)
    cache.q_values(obs, np.arange(5))
    order = np.array([4, 1, 3])
    got = cache.q_values(obs[order], order)
    np.testing.assert_allclose(got, _plain(net, obs[order]), rtol=1e-5, atol=1e-4)


def test_no_fixed_channels_is_still_the_whole_network():
    rng = np.random.default_rng(4)
    net = _net(shape=(6, 8, 8))
    cache = FirstLayerCache(net, (), slots=3)
    obs = _observations(rng, 3, shape=(6, 8, 8), dense=(0,))
    np.testing.assert_allclose(
        cache.q_values(obs, np.arange(3)), _plain(net, obs), rtol=1e-5, atol=1e-4
    )


@pytest.mark.parametrize(
    ("shape", "pool", "slots", "applies"),
    [
        ((10, 32, 32), True, 256, True),
        ((10, 8, 12), True, 4, True),  # not square: 96 cells, whole 8-cell words
        ((10, 2, 6), True, 4, False),  # 12 cells: not whole 8-cell words (the packed scan)
        ((10, 11, 11), True, 4, False),  # odd: the pool drops a row
        ((10, 8, 8), False, 4, False),  # no pool after the first convolution
        ((10, 32, 32), True, 10**6, False),  # the cache would not fit in memory
        # The limit counts the cached sums (8 kernels x 32 x 32 x 4 bytes a slot), not their
        # pooled copy: the same setups take the cache as in 0.8.1, so the same Q values.
        ((10, 32, 32), True, 16384, True),
        ((10, 32, 32), True, 16385, False),
    ],
)
def test_applies_only_where_it_computes_the_same_network(shape, pool, slots, applies):
    net = GridQNet(shape, 5, pool=pool)
    assert FirstLayerCache.applies(net, slots) is applies


def _same(a, b) -> bool:
    return a == b or (
        isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    )


@pytest.mark.parametrize("name", ["paper_static_demo", "paper_dynamic_shared"])
def test_sweep_rows_are_those_of_the_plain_forward_pass(name, monkeypatch):
    env_id = "mrpp/PaperDynamic-v0" if "dynamic" in name else "mrpp/PaperStatic-v0"
    overrides = (("guidance", "cost_to_go"),) if "demo" in name else ()
    spec = f"dqn:{ROOT / 'checkpoints' / f'{name}.pt'}"
    chunk = Chunk(0, env_id, overrides, "m", spec, 0, 0, 6, 4)
    calls = []
    q_values = FirstLayerCache.q_values
    monkeypatch.setattr(
        FirstLayerCache, "q_values", lambda self, o, s: calls.append(len(o)) or q_values(self, o, s)
    )
    cached = run_chunk(chunk)
    assert sum(calls) > 100  # the cache served the decisions
    used = DQNPolicy._first_layer
    monkeypatch.setattr(DQNPolicy, "_first_layer", lambda self, k, net, slots: None)
    plain = run_chunk(chunk)
    monkeypatch.setattr(DQNPolicy, "_first_layer", used)
    timing = ("decision_ms", "episode_decision_ms")
    for column in cached.column_names:
        if column in timing:
            continue
        mine, theirs = cached[column].to_pylist(), plain[column].to_pylist()
        assert all(_same(a, b) for a, b in zip(mine, theirs, strict=True)), column


@pytest.mark.parametrize(
    "conv",
    [
        torch.nn.Conv2d(10, 8, 5, padding=2),  # another kernel size
        torch.nn.Conv2d(10, 8, 5, padding=1),  # another kernel size, the same padding
        torch.nn.Conv2d(10, 8, 3, padding=0),  # no padding
        torch.nn.Conv2d(10, 8, 3, padding=2),  # more padding
        torch.nn.Conv2d(10, 8, 3, padding=1, stride=2),  # a stride
        torch.nn.Conv2d(10, 8, 1, padding=0),  # a smaller kernel
    ],
)
def test_a_first_convolution_of_another_shape_is_not_cached(conv):
    net = GridQNet((10, 32, 32), 5)
    net.features[0] = conv
    assert not FirstLayerCache.applies(net, 4)
