"""Faster inference for a frozen ``GridQNet`` on stacked worlds: the first convolution split
into what stays fixed through an episode and what moves.

In a global view most of the first layer's input never changes while an episode lasts: the
static obstacles, and the guidance channels while the robot's goal stays. The rest (moving
obstacles, the other robots, the robot itself, its goal, the cell ahead) is a handful of 0/1
cells. Since a convolution is linear, ``conv(x) = conv(x_fixed) + conv(x_moving)``:
``FirstLayerCache`` keeps ``conv(x_fixed)`` (bias included) per (world, robot) slot, computed by
torch whenever the slot's fixed channels differ from the ones it was computed for (compared
byte for byte every call, so a stale entry is never used), with its pooled, ReLU'd copy. A
row starts from that copy; only the pooled cells a moving cell reaches are computed again
(the cached sums plus the moving cells' weights, then pool and ReLU) in one compiled pass. The
later convolutions run in torch, each followed by a compiled pool and ReLU (torch's
channels-last pool cost more than the convolution here), then the linear layers. It is the
same function as the whole network up to float rounding (the partial sums are added in
another order: Q values agree to about 1e-6, tested), at about a third of the cost of a plain
forward pass on 32x32 maps (``benchmarks/sweep.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
import torch
from torch import nn

#: The most memory the cached first-layer sums may take (their pooled copy adds a quarter);
#: beyond it the plain forward pass.
MAX_CACHE_BYTES = 512 * 2**20


@numba.njit(cache=True, nogil=True)
def _stale_rows(obs, slots, fixed, stored, valid):
    """Rows whose fixed channels differ from their slot's stored ones (or whose slot holds
    nothing yet); copies the new bytes in. ``obs`` uint8 [R, C, H, W]."""
    rows = obs.shape[0]
    stale = np.zeros(rows, dtype=np.bool_)
    for r in range(rows):
        slot = slots[r]
        same = valid[slot]
        for j in range(fixed.shape[0]):
            channel = obs[r, fixed[j]]
            mine = stored[slot, j]
            if same:
                for y in range(channel.shape[0]):
                    for x in range(channel.shape[1]):
                        if channel[y, x] != mine[y, x]:
                            same = False
                            break
                    if not same:
                        break
            if not same:
                mine[:, :] = channel
        if not same:
            # The earlier channels were compared equal, so they hold the new bytes already.
            stale[r] = True
            valid[slot] = True
    return stale


@numba.njit(cache=True, nogil=True)
def _pool_relu(src, out):
    """``relu(maxpool2(src))`` of float32 ``[R, H, W, K]`` (channels last) into ``out`` float32
    ``[R, H // 2, W // 2, K]`` (a last odd row or column dropped, as torch's pool does)."""
    rows, height, width, kernels = src.shape
    for r in range(rows):
        for i in range(height // 2):
            for m in range(width // 2):
                for k in range(kernels):
                    best = max(
                        max(src[r, 2 * i, 2 * m, k], src[r, 2 * i, 2 * m + 1, k]),
                        max(src[r, 2 * i + 1, 2 * m, k], src[r, 2 * i + 1, 2 * m + 1, k]),
                    )
                    out[r, i, m, k] = best if best > 0.0 else np.float32(0.0)


@numba.njit(cache=True, nogil=True)
def _first_block(obs, packed, slots, moving, cache, pooled, weights, out):
    """``relu(maxpool2(cache[slot] + conv(moving channels)))`` per row, into ``out`` float32
    [R, H/2, W/2, K]. ``cache`` float32 [slots, H, W, K], ``pooled`` its ``_pool_relu``
    [slots, H/2, W/2, K] and ``weights`` float32 [len(moving), 3, 3, K] are channels last, so
    the inner loops run over contiguous K; ``packed`` is ``obs`` seen as uint64
    [R, C, H * W / 8].

    A row starts as its slot's pooled fixed part; only the pooled cells within reach of a
    moving cell are computed again: their four sums, ``cache`` plus the moving cells' taps in
    channel, then raster order (the order of a whole-image pass, so the same floats)."""
    rows, _, height, width = obs.shape
    kernels = cache.shape[3]
    touched = np.zeros((height // 2, width // 2), dtype=np.bool_)
    todo = np.empty((touched.size, 2), dtype=np.int64)
    acc = np.empty((height, width, kernels), dtype=np.float32)
    for r in range(rows):
        slot = slots[r]
        out[r] = pooled[slot]
        count = 0
        for j in range(moving.shape[0]):
            channel = obs[r, moving[j]]
            words = packed[r, moving[j]]
            for word in range(words.shape[0]):
                if words[word] == 0:  # 8 cells at once: most are empty
                    continue
                for cell in range(8 * word, 8 * word + 8):
                    y, x = cell // width, cell % width
                    if channel[y, x] == 0:
                        continue
                    # The outputs this cell reaches, and the pooled cells they fall in.
                    for oy in range(max(y - 1, 0), min(y + 2, height)):
                        for ox in range(max(x - 1, 0), min(x + 2, width)):
                            i, m = oy // 2, ox // 2
                            if not touched[i, m]:
                                touched[i, m] = True
                                todo[count, 0], todo[count, 1] = i, m
                                count += 1
        # The sums of the touched pooled cells start from the cache; the moving cells' taps
        # are added in channel, then raster order (all of them land in touched cells).
        for t in range(count):
            i, m = todo[t, 0], todo[t, 1]
            for q in range(4):
                acc[2 * i + q // 2, 2 * m + q % 2] = cache[slot, 2 * i + q // 2, 2 * m + q % 2]
        for j in range(moving.shape[0]):
            channel = obs[r, moving[j]]
            words = packed[r, moving[j]]
            for word in range(words.shape[0]):
                if words[word] == 0:
                    continue
                for cell in range(8 * word, 8 * word + 8):
                    y, x = cell // width, cell % width
                    if channel[y, x] == 0:
                        continue
                    value = np.float32(channel[y, x])
                    # Input cell (y, x) reaches output (y + 1 - dy, x + 1 - dx) by tap (dy, dx).
                    for dy in range(3):
                        oy = y + 1 - dy
                        if oy < 0 or oy >= height:
                            continue
                        for dx in range(3):
                            ox = x + 1 - dx
                            if ox < 0 or ox >= width:
                                continue
                            for k in range(kernels):
                                acc[oy, ox, k] += weights[j, dy, dx, k] * value
        for t in range(count):
            i, m = todo[t, 0], todo[t, 1]
            touched[i, m] = False
            for k in range(kernels):
                best = max(
                    max(acc[2 * i, 2 * m, k], acc[2 * i, 2 * m + 1, k]),
                    max(acc[2 * i + 1, 2 * m, k], acc[2 * i + 1, 2 * m + 1, k]),
                )
                out[r, i, m, k] = best if best > 0.0 else np.float32(0.0)


class _ConvPoolReLU:
    """``conv -> max pool 2 -> ReLU`` on channels-last tensors: torch's convolution, then
    ``_pool_relu`` (torch's channels-last pool costs more than the convolution before it on
    these small images; the same values, a max and a ReLU being exact)."""

    def __init__(self, conv: nn.Conv2d) -> None:
        self.conv = conv

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv(x).permute(0, 2, 3, 1)  # channels last: a contiguous view
        out = np.empty((len(y), y.shape[1] // 2, y.shape[2] // 2, y.shape[3]), np.float32)
        _pool_relu(np.ascontiguousarray(y.numpy()), out)
        return torch.from_numpy(out).permute(0, 3, 1, 2)


def _fused(modules: nn.Sequential) -> list[nn.Module | _ConvPoolReLU]:
    """``modules`` with each ``conv -> max pool 2 -> ReLU`` triple made one ``_ConvPoolReLU``."""
    out: list[nn.Module | _ConvPoolReLU] = []
    items = list(modules)
    k = 0
    while k < len(items):
        triple = items[k : k + 3]
        if (
            len(triple) == 3
            and isinstance(triple[0], nn.Conv2d)
            and _is_pool2(triple[1])
            and isinstance(triple[2], nn.ReLU)
        ):
            out.append(_ConvPoolReLU(triple[0]))
            k += 3
        else:
            out.append(items[k])
            k += 1
    return out


def _is_pool2(pool: nn.Module) -> bool:
    return (
        isinstance(pool, nn.MaxPool2d)
        and pool.kernel_size in (2, (2, 2))
        and pool.stride in (2, (2, 2))
        and pool.padding in (0, (0, 0))
        and pool.dilation in (1, (1, 1))
        and not pool.ceil_mode
    )


class FirstLayerCache:
    """``net``'s Q values with the first convolution's fixed part cached per slot (module
    docstring).

    Args:
        net: A ``GridQNet`` in eval mode whose first block is ``conv 3x3 (padding 1) -> max pool
            2 -> ReLU`` on an even-sized image.
        fixed_channels: The input channels that stay fixed through an episode (any choice is
            correct; the fewer recomputations the faster).
        slots: How many (world, robot) slots to keep.
    """

    def __init__(self, net: nn.Module, fixed_channels: Sequence[int], slots: int) -> None:
        conv = net.features[0]  # followed by the pool and ReLU ``applies`` checks
        channels, height, width = net.in_shape
        kernels = conv.out_channels
        fixed = np.array(sorted(set(int(c) for c in fixed_channels)), dtype=np.int64)
        self.fixed = fixed
        self.moving = np.array(
            [c for c in range(channels) if c not in set(fixed.tolist())], dtype=np.int64
        )
        weight = conv.weight.detach()
        self._fixed_weight = weight[:, torch.from_numpy(fixed)].contiguous()
        self._bias = conv.bias.detach() if conv.bias is not None else None
        self._moving_weight = np.ascontiguousarray(
            weight[:, torch.from_numpy(self.moving)].permute(1, 2, 3, 0).numpy(), dtype=np.float32
        )
        self._rest = _fused(net.features[3:])
        self._head = net.head
        self._cache = np.zeros((slots, height, width, kernels), dtype=np.float32)
        self._pooled = np.zeros((slots, height // 2, width // 2, kernels), dtype=np.float32)
        self._stored = np.zeros((slots, len(fixed), height, width), dtype=np.uint8)
        self._valid = np.zeros(slots, dtype=np.bool_)
        self._shape = (kernels, height // 2, width // 2)

    @staticmethod
    def applies(net: nn.Module, slots: int) -> bool:
        """Whether ``net`` has the first block this cache computes and ``slots`` of it fit in
        ``MAX_CACHE_BYTES``."""
        features = getattr(net, "features", None)
        if features is None or len(features) < 3 or not hasattr(net, "in_shape"):
            return False
        conv, pool, relu = features[0], features[1], features[2]
        _, height, width = net.in_shape
        shaped = (
            isinstance(conv, nn.Conv2d)
            and conv.kernel_size == (3, 3)
            and conv.padding == (1, 1)
            and conv.stride == (1, 1)
            and conv.dilation == (1, 1)
            and conv.groups == 1
            and _is_pool2(pool)
            and isinstance(relu, nn.ReLU)
            and height % 2 == 0
            and width % 2 == 0
            and (height * width) % 8 == 0
        )
        # The cached sums (their pooled copy adds a quarter on top, not counted here: the
        # same setups take the cache as before it kept one).
        return shaped and slots * conv.out_channels * height * width * 4 <= MAX_CACHE_BYTES

    @torch.inference_mode()
    def q_values(self, observations: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """``float32 [R, A]`` Q values of ``uint8 [R, C, H, W]`` 0/1 observations, row ``r``
        being slot ``slots[r]``'s (each slot at most once)."""
        obs = np.ascontiguousarray(observations, dtype=np.uint8)
        slots = np.ascontiguousarray(slots, dtype=np.int64)
        stale = _stale_rows(obs, slots, self.fixed, self._stored, self._valid)
        if stale.any():
            if len(self.fixed):
                fixed = torch.from_numpy(obs[stale][:, self.fixed]).to(torch.float32)
                part = torch.nn.functional.conv2d(fixed, self._fixed_weight, self._bias, padding=1)
                part = part.permute(0, 2, 3, 1).numpy()
            else:  # nothing fixed: the bias alone
                part = np.zeros((int(stale.sum()), *self._cache.shape[1:]), np.float32)
                part[:] = 0.0 if self._bias is None else self._bias.numpy()
            pooled = np.empty((len(part), *self._pooled.shape[1:]), np.float32)
            _pool_relu(np.ascontiguousarray(part), pooled)
            self._cache[slots[stale]] = part
            self._pooled[slots[stale]] = pooled
        first = np.empty((len(obs), self._shape[1], self._shape[2], self._shape[0]), np.float32)
        packed = obs.reshape(len(obs), obs.shape[1], -1).view(np.uint64)
        _first_block(
            obs, packed, slots, self.moving, self._cache, self._pooled, self._moving_weight, first
        )
        x = torch.from_numpy(first).permute(0, 3, 1, 2)  # channels_last [R, K, H/2, W/2]
        for module in self._rest:
            x = module(x)
        return self._head(x).numpy()
