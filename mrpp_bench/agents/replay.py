"""The replay buffer: TorchRL's ``TensorDictReplayBuffer`` over a ``LazyTensorStorage``, with the
0/1 observation images stored one bit a cell.

The suite's observations are binary images (``docs/rules.md``: one channel per kind of body,
1 where it is). Stored as bytes, a PaperStatic frame (4 robots, ``6 x 32 x 32``, observation and
next observation) takes 49 KB, so an 80 000-frame buffer fills 3.9 GB of memory and of every
``resume.pt``. ``PackedBinaryImages`` packs them with ``numpy.packbits`` when the buffer stores
a batch (TorchRL calls a buffer transform's inverse on ``extend``) and unpacks them when it is
sampled: 8x smaller, and the sampled observations are the same bytes, so training is unchanged
bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict.utils import NestedKey
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.envs.transforms import Transform

#: How ``resume.pt`` holds the buffer (a resume refuses another layout).
REPLAY_FORMAT = "packbits-1"


class PackedBinaryImages(Transform):
    """Stores 0/1 images ``[..., C, H, W]`` as ``uint8 [..., ceil(C*H*W / 8)]`` in a replay buffer.

    ``inv`` (called by ``ReplayBuffer.extend``) packs; ``forward`` (called by ``sample``)
    unpacks to ``uint8 [..., C, H, W]``, the dtype ``BatchedGridEnv`` gives (the Q network casts).

    Args:
        keys: The image entries (each packed in place).
        image_shape: ``(C, H, W)`` of one image.

    Raises:
        ValueError: On ``extend``, if an image has a value other than 0 and 1 (packing would
            lose it).
    """

    def __init__(self, keys: Sequence[NestedKey], image_shape: Sequence[int]) -> None:
        keys = list(keys)
        super().__init__(in_keys=keys, out_keys=keys, in_keys_inv=keys, out_keys_inv=keys)
        self.image_shape = tuple(int(v) for v in image_shape)
        self.cells = int(np.prod(self.image_shape))

    def _inv_apply_transform(self, images: torch.Tensor) -> torch.Tensor:
        if tuple(images.shape[-3:]) != self.image_shape:
            raise ValueError(
                f"replay buffer: images of shape {tuple(images.shape)} do not end in "
                f"{self.image_shape}, the env's observation shape"
            )
        values = images.detach().cpu().numpy()
        if values.dtype == np.uint8:
            binary = values.size == 0 or values.max() <= 1  # 200x faster than isin
        else:
            binary = bool(((values == 0) | (values == 1)).all())
        if not binary:
            raise ValueError(
                "replay buffer: observations must be 0/1 images to be stored one bit a cell, "
                f"found values {np.unique(values)[:8].tolist()}; the suite's envs give 0/1 "
                "images: check that no wrapper rescales them"
            )
        if values.dtype != np.uint8:
            values = values.astype(np.uint8)  # PettingZooWrapper's float32 0/1
        # packbits sets a bit for every nonzero value: the 1s, once the check above passed.
        flat = values.reshape(*values.shape[:-3], self.cells)
        return torch.from_numpy(np.packbits(flat, axis=-1))

    def _apply_transform(self, packed: torch.Tensor) -> torch.Tensor:
        bits = np.unpackbits(packed.numpy(), axis=-1, count=self.cells)
        return torch.from_numpy(bits.reshape(*packed.shape[:-1], *self.image_shape))


class ProportionalSampler(Sampler):
    """Proportional prioritized sampling (Schaul et al. 2016), as TorchRL's ``PrioritizedSampler``.

    Frame ``i`` is drawn with probability ``p_i / sum p``, ``p_i = (priority_i + eps) ** alpha``;
    a new frame gets the largest ``p`` so far; a sample carries ``priority_weight``, the
    importance weight ``(N P(i)) ** -beta`` divided by the largest one in the buffer (that of
    the least likely frame), as TorchRL's does.

    TorchRL's own ``PrioritizedSampler`` keeps its sums in a segment tree from its compiled
    extension, which does not load with the CPU build of torch 2.13 this project pins
    (``undefined symbol`` on import: the sampler then raises ``SumSegmentTreeFp32 is not
    available``). This is the same rule with a flat array: drawing is ``O(N)`` with
    ``torch.multinomial``, about 1 ms for 80 000 frames here against the 50-60 ms of the update
    it feeds (``benchmarks/prioritized.py``). Draws come from torch's global generator
    (seeded, and saved by ``resume.pt``).

    Args:
        capacity: The storage's capacity in frames.
        alpha: Priority exponent (0: uniform).
        beta: Importance-weight exponent.
        eps: Added to every priority, so no frame is never drawn.
    """

    def __init__(self, capacity: int, alpha: float, beta: float, eps: float = 1e-6) -> None:
        super().__init__()
        self.capacity, self.alpha, self.beta, self.eps = int(capacity), alpha, beta, eps
        self._empty()

    def _empty(self) -> None:
        self._p = torch.zeros(self.capacity, dtype=torch.float64)
        self._max_p = 1.0

    def extend(self, index: torch.Tensor) -> None:
        self._p[torch.as_tensor(index).reshape(-1)] = self._max_p

    def add(self, index: int) -> None:
        self._p[index] = self._max_p

    def sample(self, storage, batch_size: int) -> tuple[torch.Tensor, dict]:
        size = len(storage)
        if size == 0:
            raise RuntimeError("ProportionalSampler: the replay buffer is empty")
        p = self._p[:size]
        probs = p / p.sum()
        index = torch.multinomial(probs, batch_size, replacement=True, generator=self._rng)
        weight = (size * probs[index]) ** -self.beta
        weight = weight / (size * probs[probs > 0].min()) ** -self.beta
        return index, {"priority_weight": weight.to(torch.float32)}

    def update_priority(self, index, priority, *, storage=None) -> None:
        p = (torch.as_tensor(priority, dtype=torch.float64).reshape(-1) + self.eps) ** self.alpha
        self._p[torch.as_tensor(index).reshape(-1)] = p
        self._max_p = max(self._max_p, float(p.max()))

    def state_dict(self) -> dict:
        return {"p": self._p.clone(), "max_p": self._max_p}

    def load_state_dict(self, state_dict: dict) -> None:
        self._p = state_dict["p"].clone()
        self._max_p = float(state_dict["max_p"])

    def dumps(self, path) -> None:
        raise NotImplementedError("ProportionalSampler: save the buffer with state_dict()")

    def loads(self, path) -> None:
        raise NotImplementedError("ProportionalSampler: load the buffer with load_state_dict()")


def make_replay_buffer(
    capacity: int,
    batch_size: int | None,
    image_keys: Sequence[NestedKey],
    image_shape: Sequence[int],
    prioritized: tuple[float, float] | None = None,
) -> TensorDictReplayBuffer:
    """A replay buffer of ``capacity`` frames whose ``image_keys`` are stored bit-packed.

    Args:
        capacity: Frames kept (the oldest are overwritten first).
        batch_size: Frames per ``sample()`` (None: give them to every ``sample(n)``).
        image_keys: The 0/1 observation entries (observation and next observation).
        image_shape: ``(C, H, W)`` of one robot's observation.
        prioritized: ``(alpha, beta)`` for proportional prioritized sampling
            (``ProportionalSampler``: samples carry ``index`` and ``priority_weight``; update
            with ``buffer.update_priority(index, priority)``); None for uniform sampling.
    """
    if prioritized is not None:
        alpha, beta = prioritized
        return TensorDictReplayBuffer(
            storage=LazyTensorStorage(capacity),
            sampler=ProportionalSampler(capacity, alpha, beta),
            batch_size=batch_size,
            transform=PackedBinaryImages(image_keys, image_shape),
        )
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(capacity),
        batch_size=batch_size,
        transform=PackedBinaryImages(image_keys, image_shape),
    )
