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
from mrpp_bench.core.observation import ObservationBuilder
from mrpp_bench.core.rewards import compute_rewards
from mrpp_bench.core.world import (
    STAY,
    StackedWorlds,
    direction_to_relative,
    relative_to_direction,
)
from mrpp_bench.envs.mrpp_env import NUM_ACTIONS, MultiRobotGridEnv
from mrpp_bench.envs.registration import make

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
            taken from them. Evaluation plays its episodes this way (``reset_world`` with each
            episode's seed and options, ``step_arrays``; ``mrpp_bench.rollout``).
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
            for env in envs:
                if not isinstance(env, MultiRobotGridEnv) or env.config != envs[0].config:
                    raise ValueError(
                        "envs must be MultiRobotGridEnvs of one config, without wrappers"
                    )
            num_worlds = len(envs)
            overrides = {"observation_dtype": envs[0].config.observation_dtype}
        if expert not in EXPERTS:
            raise ValueError(f"expert={expert!r}: choose one of {sorted(map(str, EXPERTS))}")
        self._teacher = None if expert is None else TEACHERS[expert]()
        if int(num_worlds) < 1:
            raise ValueError(f"num_worlds must be at least 1, got {num_worlds!r}")
        if shaping < 0:
            raise ValueError(f"shaping={shaping}: give 0 (none) or a positive weight")
        if overrides.get("observation_dtype", "float32") != "float32":
            raise ValueError(
                f"observation_dtype={overrides['observation_dtype']!r}: BatchedGridEnv always "
                "stores observations as uint8 0/1 images (spec Bounded(0, 1)); drop the override"
            )
        self.shaping = float(shaping)
        num_worlds = int(num_worlds)
        super().__init__(device=device, batch_size=torch.Size([num_worlds]))
        self.env_id = env_id
        self.num_worlds = num_worlds
        self.overrides = dict(overrides)
        #: The worlds' PettingZoo envs (read ``envs[i].world`` for metrics or rendering).
        self.envs: list[MultiRobotGridEnv] = (
            envs if envs is not None else [make(env_id, **overrides) for _ in range(num_worlds)]
        )
        first = self.envs[0]
        self.num_robots = n = len(first.possible_agents)
        self.obs_shape = tuple(first.observation_space(first.possible_agents[0]).shape)
        config = first.config
        self._max_steps = config.max_steps
        self._reward_kind = config.reward
        self._relative = config.action_set == "relative"
        self._needs_relative = config.reward in ("paper", "paper_astar")
        self._lifelong = config.on_goal == "next"
        self._names = list(first.possible_agents)
        # The builder every world's env makes for itself (the same observations).
        self._observer = ObservationBuilder(
            config.view,
            config.view_radius,
            config.action_set == "relative",
            config.guidance != "none",
        )
        self._make_specs()

        w = num_worlds
        # Persistent state: the last observation of every world (zero for finished robots),
        # which robots act next, and the last flags (returned as is for worlds not reset).
        self._obs = np.zeros((w, n, *self.obs_shape), dtype=np.uint8)
        self._obs_filled = np.zeros((w, n), dtype=bool)
        self._mask = np.zeros((w, n), dtype=bool)
        self._done = np.zeros((w, n), dtype=bool)
        self._terminated = np.zeros((w, n), dtype=bool)
        self._truncated = np.zeros((w, n), dtype=bool)
        # Per-step scratch for the vectorised reward call.
        self._prev_positions = np.zeros((w, n, 2), dtype=np.int64)
        self._optimal: np.ndarray | None = None  # dtype taken from the first scenario
        self._stack: StackedWorlds | None = None  # made at the first reset (the map's size)
        self._seed = seed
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
        """Start a new episode in world ``i`` now, as ``envs[i].reset(seed=seed,
        options=options)`` does (its return value); the state is then in the arrays the next
        ``step_arrays`` reads (for players that manage episodes themselves, not collectors)."""
        return self._reset_world(i, seed, options)

    def _reset_world(
        self, i: int, seed: int | None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start a new episode in world ``i`` (``seed`` None continues its sequence)."""
        env = self.envs[i]
        observations, infos = env.reset(seed=seed, options=options)
        obs = self._obs[i]
        for k, name in enumerate(self._names):
            obs[k] = observations[name]
        self._obs_filled[i] = True
        self._mask[i] = True
        self._done[i] = False
        self._terminated[i] = False
        self._truncated[i] = False
        world = env.world
        if self._stack is None:
            self._stack = StackedWorlds(
                env.config, self.num_worlds, world.height, world.width, self.num_robots
            )
        self._stack.bind(i, world)  # the world's arrays become views of the stack's row i
        optimal = world.scenario.optimal_lengths
        if self._optimal is None:
            self._optimal = np.zeros((self.num_worlds, self.num_robots), dtype=optimal.dtype)
        self._optimal[i] = optimal
        return observations, infos

    # -- step ---------------------------------------------------------------------------------
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get((GROUP, "action"))
        if actions.device.type != "cpu":
            actions = actions.cpu()
        actions = actions.numpy().astype(np.int64, copy=False)
        return self._output(reward=self.step_arrays(actions).astype(np.float32))

    @property
    def observations(self) -> np.ndarray:
        """``uint8 [W, n, C, H, W]``: the current 0/1 observations (zero for robots done), the
        array itself (read it before the next step)."""
        return self._obs

    @property
    def live(self) -> np.ndarray:
        """``bool [W, n]``: the robots that act from the current state (the array itself)."""
        return self._mask

    @property
    def stack(self) -> StackedWorlds:
        """The worlds' state after the last step (``collision``: each robot's code)."""
        return self._stack

    def step_arrays(self, actions: np.ndarray) -> np.ndarray:
        """One step of every world from ``int64 [W, n]`` actions, without TensorDicts: the
        rewards, ``float64 [W, n]`` (0 for robots not live; ``step`` gives them as float32).
        ``observations``, ``live`` and the worlds' envs (``agents``) and arrays then hold the
        new state, as ``step`` leaves them.
        """
        actions = np.asarray(actions).reshape(self.num_worlds, self.num_robots)
        acting = self._mask  # live at the start of the step (== every world's world.live)
        bad = acting & ((actions < 0) | (actions >= NUM_ACTIONS))
        if bad.any():
            w, k = np.argwhere(bad)[0].tolist()
            raise ValueError(
                f"action for robot_{k} of world {w} is {int(actions[w, k])}, outside "
                f"Discrete({NUM_ACTIONS}): use 0..{NUM_ACTIONS - 1}"
            )
        # MultiRobotGridEnv.step over all worlds at once: the rules of World.step in one
        # compiled loop over the stacked worlds (StackedWorlds), the rest vectorised.
        chosen = np.where(acting, actions, -1)
        stack, envs = self._stack, self.envs
        headings = stack.headings  # the worlds' own (views)
        if self._relative:
            directions = relative_to_direction(np.maximum(chosen, 0), headings)
            relative_actions = chosen
        else:
            directions = np.where(chosen > 0, chosen - 1, STAY)
            relative_actions = (
                direction_to_relative(directions.reshape(-1), headings.reshape(-1)).reshape(
                    directions.shape
                )
                if self._needs_relative
                else None
            )

        prev_positions, obs = self._prev_positions, self._obs
        for i, env in enumerate(envs):
            if env.world is not stack.worlds[i]:
                raise RuntimeError(
                    f"world {i} was reset outside BatchedGridEnv (envs[{i}].reset()): reset "
                    "through the batched env instead (env.reset(), or a '_reset' entry)"
                )
        active = acting.copy()  # robots live at the start of the step
        stepping = active.any(axis=1)  # a world whose episode is over is not stepped
        prev_positions[...] = stack.positions
        if self._lifelong:
            # As MultiRobotGridEnv.step: arrivals are scored on the goal reached (the step
            # replaces it), its bound and the steps since its issue.
            goals, lengths = stack.goals.copy(), stack.goal_lb.copy()
            issued = stack.goal_issued.copy()
        stack.step(directions, stepping)
        positions, steps = stack.positions, stack.steps
        reached, collision = stack.step_reached, stack.collision
        live = stack.live  # the worlds' own flags (views): after the step, before time-outs
        max_steps, names = self._max_steps, self._names
        stepped = np.flatnonzero(stepping).tolist()
        out_of_time = [i for i in stepped if stack.worlds[i].t >= max_steps]
        # Observations of the robots live at the start of the step (as env.step gives).
        self._observer.build_stacked(stack, active, obs)

        # The end of MultiRobotGridEnv.step, over all worlds at once.
        terminated = (active & ~live) if self._lifelong else reached | (active & ~live)
        truncated = np.zeros_like(terminated)
        for i in out_of_time:
            truncated[i] = active[i] & ~terminated[i]
            live[i] = False
        finished = terminated | truncated
        for i in np.flatnonzero(finished.any(axis=1)).tolist():
            envs[i].agents = [names[k] for k in np.flatnonzero(live[i]).tolist()]
        stale = self._obs_filled & ~active
        if stale.any():  # robots done at the step before: zero observation from now on
            obs[stale] = 0
            self._obs_filled &= active
        collided = collision > 0
        if self._lifelong:
            clock = np.array([0 if w is None else w.t for w in stack.worlds], dtype=np.int64)
            steps = clock[:, None] - issued
        else:
            goals, lengths = stack.goals, self._optimal

        reward = compute_rewards(
            self._reward_kind,
            prev_positions.reshape(-1, 2),
            positions.reshape(-1, 2),
            goals.reshape(-1, 2),
            np.maximum(relative_actions, 0).reshape(-1)
            if relative_actions is not None
            else chosen.reshape(-1),
            collided.reshape(-1),
            reached.reshape(-1),
            steps.reshape(-1),
            lengths.reshape(-1),
        ).reshape(active.shape)
        if self.shaping:
            # Potential-based shaping, -k * (Manhattan distance to the goal): see Arguments.
            before = np.abs(prev_positions - goals).sum(axis=-1)
            after = np.abs(positions - goals).sum(axis=-1)
            reward = reward + self.shaping * (before - after)
        reward = np.where(active, reward, 0.0)  # float64, as the env's own step gives them

        # In place: assigning attributes of an EnvBase goes through its slow __setattr__.
        padded = ~active
        np.bitwise_or(terminated, padded, out=self._terminated)
        np.bitwise_or(truncated, padded, out=self._truncated)
        np.bitwise_or(self._terminated, self._truncated, out=self._done)
        self._mask[:] = live
        return reward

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
        done, terminated, truncated = self._done, self._terminated, self._truncated
        group = {
            "observation": torch.from_numpy(self._obs.copy()),
            "mask": torch.from_numpy(self._mask.copy()),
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
        stack = self._stack
        directions = self._teacher.directions(
            stack.worlds,
            stack.obstacles,
            stack.moving_grid,
            stack.robot_grid,
            stack.positions,
            stack.goals,
            self._mask,
        )
        actions = directions_to_actions(
            directions, stack.headings, "relative" if self._relative else "absolute"
        )
        return np.where(self._mask, actions, 0)

    def close(self, *, raise_if_closed: bool = True) -> None:
        for env in self.envs:
            env.close()
        super().close(raise_if_closed=raise_if_closed)


_FLAGS = ("done", "terminated", "truncated")
_CPU = torch.device("cpu")
