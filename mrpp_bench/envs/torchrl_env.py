"""A TorchRL-native batch of mrpp-bench worlds (the ``learn`` extra: imports torch).

``BatchedGridEnv`` steps N worlds of one registered id per call and returns stacked tensors, with
the keys, padding and seeding of ``torchrl.envs.PettingZooWrapper`` (default group map,
``use_mask=True``, ``categorical_actions=True``, ``done_on_any=False``), transition for
transition (``tests/envs/test_torchrl_batched.py`` checks it world by world). It is the fast path
for training; the wrapper is the interoperable one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from mrpp_bench.baselines.teacher import TEACHERS, directions_to_actions
from mrpp_bench.core.world import StackedWorlds
from mrpp_bench.envs.mrpp_env import NUM_ACTIONS, MultiRobotGridEnv
from mrpp_bench.envs.registration import make
from mrpp_bench.envs.stacked import StackedEnvs, check_worlds

#: The group of every robot: ``PettingZooWrapper``'s default group map puts ``robot_0 ..
#: robot_{n-1}`` (names ``<prefix>_<int>``) in one group named by the prefix.
GROUP = "robot"

__all__ = ["EXPERTS", "GROUP", "BatchedGridEnv"]

#: The experts ``BatchedGridEnv(expert=...)`` can label states with (None: no label).
EXPERTS = (None, *TEACHERS)


class BatchedGridEnv(EnvBase):
    """``num_worlds`` worlds of one registered id, stepped together, as one TorchRL env.

    Each world is a ``MultiRobotGridEnv`` (``mrpp_bench.make(env_id, **overrides)``, in
    ``self.envs``) driven through the same core rules as its ``step`` (``World.step``'s kernel,
    the reward functions, the observation builder), without the per-robot dicts and infos: the
    worlds' state lives in one ``StackedWorlds`` (each ``envs[i].world`` views its row), so a
    step runs the rules and builds the observations of every world in one compiled call each. Batch
    size ``[W]`` (``W = num_worlds``); ``n`` robots per world; the transitions of world ``i`` are
    those of ``PettingZooWrapper(mrpp_bench.make(env_id, **overrides), use_mask=True,
    categorical_actions=True, done_on_any=False, seed=seed + i)`` with its default group map,
    bit for bit (observations as ``uint8`` here).

    Observation:
        ``("robot", "observation")``: ``uint8 [W, n, C, H, W]``, the env's ``float32`` 0/1
        images stored compactly (spec ``Bounded(0, 1, dtype=torch.uint8)``; ``.float()`` gives
        the wrapper's values). ``("robot", "mask")``: ``bool [W, n]``, True for the robots that
        act from this state (live, in ``env.agents``): use the root one as the loss mask (the
        ``"next"`` one is already False on a robot's final transition). From the state after a
        robot's final transition on, its mask is False, and the ``"next"`` observations of its
        later (padding) transitions are zero.

    Action:
        ``("robot", "action")``: ``int64 [W, n]``, ``Categorical(5)`` per robot (the id's
        ``absolute`` or ``relative`` action set). Only live robots' actions are used; the others
        may hold anything in range.

    Reward:
        ``("robot", "reward")``: ``float32 [W, n, 1]``, the id's reward for robots live at the
        start of the step, 0 for robots done before it.

    Episode end:
        ``("robot", "done" | "terminated" | "truncated")``: ``bool [W, n, 1]``, the robot's flags
        at the step it finishes, and all three True at every later step (padding, with zero
        observation and reward and mask False). Root ``"done" | "terminated" | "truncated"``:
        ``bool [W, 1]``, each the AND over the world's robots, as the wrapper aggregates with
        ``done_on_any=False``; so a robot arriving on the last step while another is truncated
        gives root done True with terminated and truncated both False (use the per-robot keys).
        ``reset(td)`` with a root ``"_reset"`` ``[W, 1]`` (what collectors and
        ``step_and_maybe_reset`` pass) starts new episodes only in the worlds where it is True
        (``("robot", "_reset")`` alone resets nothing: a robot done mid-episode waits for its
        world); ``reset()`` without ``"_reset"`` resets every world.

    Seeding:
        As the wrapper does: world ``i`` is reset with ``seed + i`` at construction and then
        without a seed at every ``reset`` (continuing its seeded sequence), so the first episode
        returned is the second of that sequence. ``set_seed(s)`` re-bases the worlds the same way
        the wrapper's does: world ``i`` is reset with ``s + i`` at once and the next ``reset``
        continues from there.

    Arguments:
        env_id: A registered id, e.g. ``"mrpp/PaperStatic-v0"``.
        num_worlds: Number of worlds ``W`` (the batch size).
        seed: World ``i`` is seeded ``seed + i``; ``None`` seeds every world from fresh entropy.
        device: Device of the output tensors (the worlds run on the CPU).
        shaping: For learners: ``k > 0`` adds ``k * (d_before - d_after)`` to a live robot's
            reward, ``d`` the Manhattan distance to the goal it held before the step:
            potential-based shaping (Ng et al. 1999), which sums to ``k * (d_start - d_end)``
            over a robot's episode, so loops earn nothing (lifelong: per goal, from its issue
            to its arrival). Default 0: the id's reward, equal to the wrapper's.
        expert: ``"cost_to_go"`` or ``"pibt_state"`` adds ``("robot", "expert_action")``,
            ``int64 [W, n]``, to every state returned: the action that memoryless expert of
            ``mrpp_bench.baselines.teacher`` takes from exactly that state (the labels of the
            DQN's ``demo`` recipe; the method of the same name acts the same through
            PettingZoo). Meaningful where the mask is True. Default ``None``: no label.
        envs: The worlds' envs, made by the caller (``MultiRobotGridEnv`` s of ``env_id``, no
            wrappers, ``float32`` observations): ``num_worlds`` and ``overrides`` are then
            taken from them, and no world is reset until the caller resets it (``reset``, or
            ``reset_world`` with an episode's seed and options, as evaluation plays them:
            ``mrpp_bench.rollout``).
        **overrides: Config fields passed to ``mrpp_bench.make``, e.g. ``max_steps=64``.

    Example::

        env = BatchedGridEnv("mrpp/PaperStatic-v0", num_worlds=16, seed=0)
        collector = torchrl.collectors.Collector(
            env, policy, frames_per_batch=1024, total_frames=-1,
            auto_register_policy_transforms=False,
        )
    """

    def __init__(
        self,
        env_id: str,
        num_worlds: int = 16,
        seed: int | None = 0,
        device: torch.device | str = "cpu",
        shaping: float = 0.0,
        expert: str | None = None,
        envs: Sequence[MultiRobotGridEnv] | None = None,
        **overrides: Any,
    ) -> None:
        if envs is not None:
            envs = list(envs)
            check_worlds(envs)
            num_worlds = len(envs)
            overrides = {"observation_dtype": envs[0].config.observation_dtype}
        if expert not in EXPERTS:
            raise ValueError(f"expert={expert!r}: choose one of {sorted(map(str, EXPERTS))}")
        self._teacher = None if expert is None else TEACHERS[expert]()
        if int(num_worlds) < 1:
            raise ValueError(f"num_worlds must be at least 1, got {num_worlds!r}")
        if overrides.get("observation_dtype", "float32") != "float32":
            raise ValueError(
                f"observation_dtype={overrides['observation_dtype']!r}: BatchedGridEnv always "
                "stores observations as uint8 0/1 images (spec Bounded(0, 1)); drop the override"
            )
        num_worlds = int(num_worlds)
        super().__init__(device=device, batch_size=torch.Size([num_worlds]))
        self.env_id = env_id
        self.num_worlds = num_worlds
        self.overrides = dict(overrides)
        #: The worlds' PettingZoo envs (read ``envs[i].world`` for metrics or rendering).
        self.envs: list[MultiRobotGridEnv] = (
            envs if envs is not None else [make(env_id, **overrides) for _ in range(num_worlds)]
        )
        self._core = StackedEnvs(self.envs, shaping)
        self.num_robots = self._core.num_robots
        self.obs_shape = self._core.obs_shape
        self._relative = self._core.relative
        self._make_specs()
        self._seed = seed
        if envs is None:
            self._seed_worlds(seed)

    # -- specs --------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        w, n, device = self.num_worlds, self.num_robots, self.device
        flag = {"n": 2, "dtype": torch.bool, "device": device}
        self.observation_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "observation": Bounded(
                            0, 1, shape=(w, n, *self.obs_shape), dtype=torch.uint8, device=device
                        ),
                        "mask": Categorical(shape=(w, n), **flag),
                        **(
                            {}
                            if self._teacher is None
                            else {
                                "expert_action": Categorical(
                                    NUM_ACTIONS, shape=(w, n), dtype=torch.int64, device=device
                                )
                            }
                        ),
                    },
                    shape=(w, n),
                    device=device,
                )
            },
            shape=(w,),
            device=device,
        )
        self.full_action_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "action": Categorical(
                            NUM_ACTIONS, shape=(w, n), dtype=torch.int64, device=device
                        )
                    },
                    shape=(w, n),
                    device=device,
                )
            },
            shape=(w,),
            device=device,
        )
        self.full_reward_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "reward": Unbounded(shape=(w, n, 1), dtype=torch.float32, device=device),
                    },
                    shape=(w, n),
                    device=device,
                )
            },
            shape=(w,),
            device=device,
        )
        self.full_done_spec = Composite(
            {
                **{key: Categorical(shape=(w, 1), **flag) for key in _FLAGS},
                GROUP: Composite(
                    {key: Categorical(shape=(w, n, 1), **flag) for key in _FLAGS},
                    shape=(w, n),
                    device=device,
                ),
            },
            shape=(w,),
            device=device,
        )

    # -- seeding ------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        # PettingZooWrapper._set_seed resets its env with the seed at once; the same here.
        self._seed = seed
        self._seed_worlds(seed)

    def _seed_worlds(self, seed: int | None) -> None:
        for i in range(self.num_worlds):
            self._reset_world(i, None if seed is None else seed + i)

    # -- reset --------------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        if kwargs:
            raise TypeError(f"BatchedGridEnv.reset got unexpected arguments {sorted(kwargs)}")
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:
            worlds = range(self.num_worlds)
        else:
            worlds = np.flatnonzero(reset.reshape(self.num_worlds).cpu().numpy()).tolist()
        for i in worlds:
            self._reset_world(i, None)
        return self._output(reward=None)

    def reset_world(
        self, i: int, seed: int | None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """``StackedEnvs.reset_world``: a new episode in world ``i`` now, outside TorchRL's
        reset (for players that manage episodes themselves, not collectors)."""
        return self._core.reset_world(i, seed, options)

    def _reset_world(self, i: int, seed: int | None) -> None:
        self._core.reset_world(i, seed)

    # -- step ---------------------------------------------------------------------------------
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get((GROUP, "action"))
        if actions.device.type != "cpu":
            actions = actions.cpu()
        actions = actions.numpy().astype(np.int64, copy=False)
        return self._output(reward=self.step_arrays(actions).astype(np.float32))

    @property
    def observations(self) -> np.ndarray:
        """``StackedEnvs.observations`` (uint8 0/1, the array itself)."""
        return self._core.obs

    @property
    def live(self) -> np.ndarray:
        """``StackedEnvs.live``: the robots that act from the current state."""
        return self._core.mask

    @property
    def stack(self) -> StackedWorlds:
        """The worlds' ``StackedWorlds`` (None before the first reset)."""
        return self._core.stack

    def step_arrays(self, actions: np.ndarray) -> np.ndarray:
        """``StackedEnvs.step``: one step from ``int64 [W, n]`` actions, without TensorDicts;
        the ``float64 [W, n]`` rewards (``step`` gives them as float32)."""
        return self._core.step(actions)

    def _step_proc_data(self, next_tensordict_out: TensorDictBase) -> TensorDictBase:
        # EnvBase.step reshapes rewards and fills missing done keys here; ``_step`` already
        # returns the reward at its spec shape and every done key, so there is nothing to do
        # (and skipping the generic walk over the specs saves about a tenth of a collector step)
        # unless type checks were asked for.
        if self.run_type_checks:
            return super()._step_proc_data(next_tensordict_out)
        return next_tensordict_out

    # -- output -------------------------------------------------------------------------------
    def _output(self, reward: np.ndarray | None) -> TensorDictBase:
        """A new TensorDict of the current state (copies: later steps do not change it)."""
        w, n = self.num_worlds, self.num_robots
        core = self._core
        done, terminated, truncated = core.done, core.terminated, core.truncated
        group = {
            "observation": torch.from_numpy(core.obs.copy()),
            "mask": torch.from_numpy(core.mask.copy()),
            "done": torch.from_numpy(done.reshape(w, n, 1).copy()),
            "terminated": torch.from_numpy(terminated.reshape(w, n, 1).copy()),
            "truncated": torch.from_numpy(truncated.reshape(w, n, 1).copy()),
        }
        if reward is not None:
            group["reward"] = torch.from_numpy(reward.reshape(w, n, 1))
        if self._teacher is not None:
            group["expert_action"] = torch.from_numpy(self._expert_actions())
        out = TensorDict._new_unsafe(
            {
                GROUP: TensorDict._new_unsafe(group, batch_size=torch.Size([w, n]), device=_CPU),
                "done": torch.from_numpy(done.all(axis=1, keepdims=True)),
                "terminated": torch.from_numpy(terminated.all(axis=1, keepdims=True)),
                "truncated": torch.from_numpy(truncated.all(axis=1, keepdims=True)),
            },
            batch_size=self.batch_size,
            device=_CPU,
        )
        if self.device != _CPU:
            out = out.to(self.device, non_blocking=True)
        return out

    def _expert_actions(self) -> np.ndarray:
        """The teacher's action for every robot in the current state (0 for robots not live)."""
        stack, mask = self._core.stack, self._core.mask
        directions = self._teacher.directions(
            stack.worlds,
            stack.obstacles,
            stack.moving_grid,
            stack.robot_grid,
            stack.positions,
            stack.goals,
            mask,
        )
        actions = directions_to_actions(
            directions, stack.headings, "relative" if self._relative else "absolute"
        )
        return np.where(mask, actions, 0)

    def close(self, *, raise_if_closed: bool = True) -> None:
        for env in self.envs:
            env.close()
        super().close(raise_if_closed=raise_if_closed)


_FLAGS = ("done", "terminated", "truncated")
_CPU = torch.device("cpu")
