"""The Q network: VGG-style blocks of 3x3 convolutions with max pooling, then fully connected
layers, one Q value per action; shared by the robots or one per robot (TorchRL's
``MultiAgentNetBase``)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torchrl.modules.models.multiagent import MultiAgentNetBase


class GridQNet(nn.Module):
    """Q values of one robot's observation.

    Each block is ``conv 3x3 (padding 1) -> max pool 2x2 -> ReLU`` (the same values as ReLU
    then pool; the pool is skipped once the image is 1 cell wide), then ``hidden`` fully
    connected layers with ReLU and a linear head.
    Inputs may be uint8 (stored compactly): they are cast to float here. Any leading dimensions
    are folded into one batch dimension for the convolutions, which run in ``channels_last``
    memory format (faster on CPU here; the same values up to float rounding).

    Args:
        in_shape: ``(C, H, W)`` of an observation.
        num_actions: Q values per observation.
        channels: Output channels of each convolution block.
        hidden: Widths of the fully connected layers before the head.
        pool: Pool after each block (False: none, so the cells next to the robot keep their
            places in a small local view, at several times the cost).
    """

    def __init__(
        self,
        in_shape: Sequence[int],
        num_actions: int,
        channels: Sequence[int] = (8, 16, 32),
        hidden: Sequence[int] = (128,),
        device: torch.device | str | None = None,
        pool: bool = True,
    ) -> None:
        super().__init__()
        c, h, w = (int(v) for v in in_shape)
        self.in_shape = (c, h, w)
        #: Layout of the convolutions' input (``vmap_forward`` needs the default one).
        self.memory_format = torch.channels_last
        layers: list[nn.Module] = []
        for out in channels:
            layers.append(nn.Conv2d(c, out, 3, padding=1, device=device))
            if pool and min(h, w) >= 2:
                # Pool before ReLU: the same values as ReLU then pool (ReLU is monotone), with
                # ReLU on a quarter of the cells (1.5x faster inference here).
                layers.append(nn.MaxPool2d(2))
                h, w = h // 2, w // 2
            layers.append(nn.ReLU())
            c = out
        self.features = nn.Sequential(*layers, nn.Flatten())
        width = c * h * w
        head: list[nn.Module] = []
        for size in hidden:
            head += [nn.Linear(width, size, device=device), nn.ReLU()]
            width = size
        head.append(nn.Linear(width, num_actions, device=device))
        self.head = nn.Sequential(*head)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        lead = observation.shape[:-3]
        x = observation.reshape(-1, *self.in_shape).to(torch.float32)
        x = x.contiguous(memory_format=self.memory_format)
        q = self.head(self.features(x))
        return q.reshape(*lead, q.shape[-1])


class MultiRobotQNet(MultiAgentNetBase):
    """``GridQNet`` over ``[..., n_robots, C, H, W]`` observations.

    ``share_params=True`` applies one network to every robot (the study's shared Q); ``False``
    gives each robot its own parameters (stacked, as ``MultiAgentNetBase`` keeps them), each
    applied to its robot's slice in a loop: 2x faster per update on CPU here than the base
    class's ``torch.vmap``, which turns the convolutions into slow grouped ones and cannot use
    ``channels_last``.

    Args:
        n_robots: Robots in the group.
        share_params: One network for all robots, or one each.
        in_shape: ``(C, H, W)``.
        num_actions: Actions per robot.
        channels: Convolution block widths.
        hidden: Fully connected widths.
        pool: Pool after each block (``GridQNet``).
    """

    def __init__(
        self,
        n_robots: int,
        share_params: bool,
        in_shape: Sequence[int],
        num_actions: int,
        channels: Sequence[int] = (8, 16, 32),
        hidden: Sequence[int] = (128,),
        device: torch.device | str | None = None,
        pool: bool = True,
    ) -> None:
        self.pool = bool(pool)
        self.in_shape = tuple(int(v) for v in in_shape)
        self.num_actions = int(num_actions)
        self.channels = tuple(int(v) for v in channels)
        self.hidden = tuple(int(v) for v in hidden)
        super().__init__(
            n_agents=n_robots,
            centralized=False,
            share_params=share_params,
            agent_dim=-4,
            device=device,
        )

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        if len(inputs) != 1:
            return super().forward(*inputs)
        x = self._pre_forward_check(inputs[0])
        if self.share_params:
            # What the base class does for shared parameters, without its check that the
            # output holds n_agents robots: any number of robot rows goes (skip_padding).
            with self.params.to_module(self._empty_net, preserve_module_state=False):
                return self._empty_net(x)
        robot_dim = x.ndim - 4
        outputs = []
        for k in range(self.n_agents):
            # ``self.params`` is whatever set is bound now (the loss swaps in the target's).
            with self.params[k].to_module(self._empty_net):
                outputs.append(self._empty_net(x.select(robot_dim, k)))
        return torch.stack(outputs, robot_dim)

    def robot_networks(self) -> list[GridQNet]:
        """Stand-alone copies of the networks for inference: one if shared, else one per robot
        (in that order), in ``channels_last`` memory format (about 2x faster on CPU here).
        They are copies: later updates of this network do not reach them."""
        nets = []
        count = 1 if self.share_params else self.n_agents
        for k in range(count):
            params = self.params if self.share_params else self.params[k]
            net = GridQNet(
                self.in_shape, self.num_actions, self.channels, self.hidden, pool=self.pool
            )
            state = {key: value.detach().clone() for key, value in params.flatten_keys(".").items()}
            net.load_state_dict(state)
            nets.append(net.eval().to(memory_format=torch.channels_last))
        return nets

    def _build_single_net(self, *, device: torch.device | str | None, **kwargs) -> nn.Module:
        return GridQNet(
            self.in_shape, self.num_actions, self.channels, self.hidden, device, self.pool
        )

    def _pre_forward_check(self, inputs: torch.Tensor) -> torch.Tensor:
        if inputs.ndim < 4 or tuple(inputs.shape[-3:]) != self.in_shape:
            raise ValueError(
                f"observations must be [..., {self.n_agents}, {', '.join(map(str, self.in_shape))}]"
                f", got {tuple(inputs.shape)}"
            )
        # A shared network is the same for every robot: it also takes one robot a frame
        # (training with skip_padding feeds it the live robots that way).
        allowed = (self.n_agents, 1) if self.share_params else (self.n_agents,)
        if inputs.shape[-4] not in allowed:
            raise ValueError(
                f"expected {' or '.join(map(str, allowed))} robots at dimension -4, got "
                f"{inputs.shape[-4]} (observations are [..., robots, C, H, W])"
            )
        return inputs


def vmap_forward(net: MultiRobotQNet, observations: torch.Tensor) -> torch.Tensor:
    """``net`` evaluated the way ``MultiAgentNetBase`` does it (``torch.vmap`` over the stacked
    per-robot parameters, convolutions in the default layout): the reference that
    ``MultiRobotQNet``'s loop over robots is tested and benchmarked against."""
    single = net._empty_net
    single.memory_format = torch.contiguous_format  # vmap cannot query channels_last
    try:
        return MultiAgentNetBase.forward(net, observations)
    finally:
        single.memory_format = torch.channels_last
