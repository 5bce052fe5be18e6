"""stable-baselines3 with one policy shared by the robots, through SuperSuit (the ``sb3`` extra).

SuperSuit turns an id into a vector env with one slot per robot (``black_death_v3``, then
``pettingzoo_env_to_vec_env_v1`` and ``concat_vec_envs_v1``): every robot is a sample of the
same policy, which is parameter sharing. Three things SB3 needs on top, which this module adds:

- ``RobotVecEnv``, an SB3 ``VecEnv`` over SuperSuit's gymnasium vector env. SuperSuit's
  ``base_class="stable_baselines3"`` wrapper fails on ``seed`` (its concatenated env has no
  ``seed``), and under ``black_death_v3`` a robot's arrival is never a ``done``: PPO would read
  the zero observations after it as the rest of that robot's episode. Here a robot's arrival
  (or its truncation, flagged ``TimeLimit.truncated`` so SB3 bootstraps it) is its slot's
  ``done``, with the real last observation in ``terminal_observation``; until its world
  restarts, the slot plays padding steps, each its own one-step episode of a zero observation
  and reward 0, so no return crosses from a robot's episode into padding. (SB3 has no mask, so
  the padding steps stay in the rollouts; they are the price of fixed slots.)
- ``LocalViewCNN``, a features extractor that fits 11x11 local views (SB3's ``NatureCNN``
  starts with an 8x8 convolution of stride 4).
- ``SB3Policy``, a trained model as a method of the suite (``run_episode``, ``eval``, sweeps).

Observations are ``observation_dtype="uint8"`` (0/255), the image encoding SB3 normalises.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
import supersuit
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from mrpp_bench.baselines.base import Policy
from mrpp_bench.envs import make


def make_vec_env(
    env_id: str, num_worlds: int = 4, shaping: float = 0.0, **overrides: Any
) -> RobotVecEnv:
    """``num_worlds`` copies of ``env_id`` as one SB3 vector env with a slot per robot.

    Args:
        env_id: A registered id.
        num_worlds: Worlds stepped together (slots: ``num_worlds * num_robots``).
        shaping: Potential-based shaping added to the learner's reward (``RobotVecEnv``);
            0 leaves the id's reward as it is.
        **overrides: Config overrides (``observation_dtype`` is ``"uint8"`` unless given).
    """
    if num_worlds < 1:
        raise ValueError(f"num_worlds={num_worlds}: give at least 1")
    env = make(env_id, **{"observation_dtype": "uint8", **overrides})
    vec = supersuit.pettingzoo_env_to_vec_env_v1(supersuit.black_death_v3(env))
    vec = supersuit.concat_vec_envs_v1(vec, num_worlds, num_cpus=0, base_class="gymnasium")
    return RobotVecEnv(vec, env.config, shaping)


class RobotVecEnv(VecEnv):
    """An SB3 vector env over SuperSuit's, with each robot's end reported as its slot's done.

    With ``shaping = k > 0`` a robot's step also earns ``k * (d_before - d_after)``, ``d`` the
    Manhattan distance from its cell to its goal (potential-based shaping, Ng et al. 1999, with
    the potential ``-k * d``, both distances to the goal held before the step): over an
    episode it sums to ``k * (d_start - d_end)`` (lifelong: per goal, from its issue to its
    arrival), so a loop earns nothing and the best policy for the id's reward stays the best.
    Results and metrics never see it: only the learner's reward has it.

    Args:
        vec: ``concat_vec_envs_v1(..., base_class="gymnasium")`` of a ``black_death_v3`` env.
        config: That env's config (robot count, ``max_steps``, ``on_goal``, ``collision``).
        shaping: The shaping weight ``k`` (0: none).
    """

    #: The slots are robots of ``rgb_array``-less worlds (SB3 reads it from every slot).
    render_mode = None

    def __init__(self, vec: Any, config: Any, shaping: float = 0.0) -> None:
        super().__init__(vec.num_envs, vec.observation_space, vec.action_space)
        if shaping < 0:
            raise ValueError(f"shaping={shaping}: give 0 (none) or a positive weight")
        self.vec = vec
        self.config = config
        self.shaping = shaping
        self._distance = np.zeros(self.num_envs)
        self._goal: list[tuple[int, int] | None] = [None] * self.num_envs
        self._finished = np.zeros(self.num_envs, dtype=bool)
        self._seed: int | None = None
        self._actions: np.ndarray | None = None

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next ``reset`` (world ``k`` gets ``seed + k``; later resets go on from it)."""
        self._seed = seed
        return [seed] * self.num_envs

    def reset(self) -> np.ndarray:
        observations, infos = self.vec.reset(seed=self._seed)
        self._seed = None
        self.reset_infos = list(infos)
        self._finished[:] = False
        for i, info in enumerate(infos):
            self._start_potential(i, info)
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        observations, rewards, terms, truncs, infos = self.vec.step(self._actions)
        infos = [dict(info) for info in infos]
        rewards = np.asarray(rewards, dtype=np.float32).copy()
        world_over = np.asarray(terms, dtype=bool) | np.asarray(truncs, dtype=bool)
        dones = np.zeros(self.num_envs, dtype=bool)
        for i, info in enumerate(infos):
            if world_over[i] or self._finished[i]:
                # Padding, or the empty step that ends a world: a one-step zero episode.
                dones[i] = True
                info.setdefault("terminal_observation", observations[i].copy())
                continue
            if self.shaping and info:
                # Both distances to the goal held before the step (lifelong: an arrival's new
                # goal starts its own potential from the next step).
                after = _manhattan(info["cell"], self._goal[i])
                rewards[i] += self.shaping * (self._distance[i] - after)
                self._start_potential(i, info)
            ended, truncated = self._robot_ended(info)
            if ended:
                dones[i] = True
                info["terminal_observation"] = observations[i].copy()
                if truncated:
                    info["TimeLimit.truncated"] = True
                observations[i] = 0
                self._finished[i] = True
        # A world that ended restarts: its slots begin new robot episodes (the reset's infos
        # are merged into this step's by SuperSuit).
        for i in np.flatnonzero(world_over):
            self._finished[i] = False
            self._start_potential(i, infos[i])
        return observations, rewards, dones, infos

    def _start_potential(self, i: int, info: dict) -> None:
        """Slot ``i``'s goal and distance to it, from its info (none for an empty info)."""
        if "cell" in info:
            self._goal[i] = tuple(info["goal"])
            self._distance[i] = _manhattan(info["cell"], self._goal[i])

    def _robot_ended(self, info: dict) -> tuple[bool, bool]:
        """(ended, truncated) of a robot from its info of this step."""
        if not info:
            return False, False
        terminated = (self.config.on_goal != "next" and bool(info["reached"])) or (
            self.config.collision == "terminate" and info["collided"] != 0
        )
        truncated = not terminated and info["steps"] >= self.config.max_steps
        return terminated or truncated, truncated

    def close(self) -> None:
        self.vec.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any):
        raise AttributeError(f"RobotVecEnv slots are robots, not envs: no {method_name}()")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


def _manhattan(cell: Sequence[int], goal: Sequence[int]) -> float:
    return float(abs(cell[0] - goal[0]) + abs(cell[1] - goal[1]))


class LocalViewCNN(BaseFeaturesExtractor):
    """Two 3x3 convolutions (the second of stride 2) and a linear layer: for small (local-view)
    robot images.

    Args:
        observation_space: ``Box(0, 255, (C, H, W), uint8)`` (SB3 divides by 255 first).
        features_dim: Size of the features the policy and value heads read.
    """

    def __init__(self, observation_space: gymnasium.spaces.Box, features_dim: int = 128) -> None:
        super().__init__(observation_space, features_dim)
        channels = observation_space.shape[0]
        self.cnn = nn.Sequential(
            nn.Conv2d(channels, 16, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            flat = self.cnn(torch.zeros(1, *observation_space.shape)).shape[1]
        self.linear = nn.Sequential(nn.Linear(flat, features_dim), nn.ReLU())

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.linear(self.cnn(observations))


#: ``policy_kwargs`` for ``PPO("CnnPolicy", ...)`` on the suite's robot images.
POLICY_KWARGS: dict[str, Any] = {
    "features_extractor_class": LocalViewCNN,
    "features_extractor_kwargs": {"features_dim": 128},
    "net_arch": [64],
}


class SB3Policy(Policy):
    """A trained SB3 model acting for every live robot (one batched ``predict`` a step).

    Sampled actions (``deterministic=False``) come from torch draws seeded, step by step, from
    a ``numpy.random.Generator`` of each episode's reset seed (torch's global generator is left
    as it was), as ``PPOPolicy``'s do.

    Args:
        model: A trained algorithm (``PPO``, ``A2C``, ``DQN``) on ``make_vec_env``'s slots.
        deterministic: Greedy actions (default) or samples.
    """

    name = "sb3"

    def __init__(self, model: BaseAlgorithm, deterministic: bool = True) -> None:
        super().__init__()
        self.model = model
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
        self._rng = np.random.default_rng(seed)

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        agents = list(observations)
        batch = np.stack([observations[a] for a in agents])
        if batch.dtype != np.uint8:  # a float32 env: the bytes the model was trained on
            batch = (batch * 255).astype(np.uint8)
        if self.deterministic:
            actions, _ = self.model.predict(batch, deterministic=True)
        else:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(int(self._rng.integers(2**63)))
                actions, _ = self.model.predict(batch, deterministic=False)
        return {agent: int(action) for agent, action in zip(agents, actions, strict=True)}
