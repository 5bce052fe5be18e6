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


def make_replay_buffer(
    capacity: int, batch_size: int, image_keys: Sequence[NestedKey], image_shape: Sequence[int]
) -> TensorDictReplayBuffer:
    """A uniform replay buffer of ``capacity`` frames whose ``image_keys`` are stored bit-packed.

    Args:
        capacity: Frames kept (the oldest are overwritten first).
        batch_size: Frames per ``sample()``.
        image_keys: The 0/1 observation entries (observation and next observation).
        image_shape: ``(C, H, W)`` of one robot's observation.
    """
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(capacity),
        batch_size=batch_size,
        transform=PackedBinaryImages(image_keys, image_shape),
    )
