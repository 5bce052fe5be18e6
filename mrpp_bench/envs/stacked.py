"""Worlds of one config stepped together, in numpy only (no torch): ``StackedEnvs``.

``MultiRobotGridEnv.step``'s rules over every world at once: the worlds' state lives in one
``StackedWorlds`` (each env's ``world`` views its row), so a step runs the rules and builds the
observations of every world in one compiled call each, and the rest is vectorised. It is what
``BatchedGridEnv`` (the TorchRL env, ``mrpp_bench.envs.torchrl_env``) steps, and what evaluation
plays episodes in (``mrpp_bench.rollout``): a world's transitions are its env's own, bit for bit
(tested world by world against the PettingZoo env).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mrpp_bench.core.observation import ObservationBuilder
from mrpp_bench.core.rewards import compute_rewards
from mrpp_bench.core.world import (
    STAY,
    StackedWorlds,
    direction_to_relative,
    relative_to_direction,
)
from mrpp_bench.envs.mrpp_env import NUM_ACTIONS, MultiRobotGridEnv

__all__ = ["StackedEnvs", "check_worlds"]


def check_worlds(envs: Sequence[Any]) -> None:
    """Raise ``ValueError`` unless ``envs`` are plain ``MultiRobotGridEnv`` s of one config."""
    if not envs:
        raise ValueError("envs must hold at least one env")
    for env in envs:
        if not isinstance(env, MultiRobotGridEnv) or env.config != envs[0].config:
            raise ValueError("envs must be MultiRobotGridEnvs of one config, without wrappers")


class StackedEnvs:
    """``len(envs)`` envs of one config stepped together (numpy arrays in, numpy arrays out).

    No world is reset here until ``reset_world`` resets it. Arrays (each ``[W, n]`` unless
    said; the same array objects for the whole life of this object, updated in place):
    ``obs`` (``uint8 [W, n, C, H, W]``, the 0/1 observations of the robots live at the start
    of the last step, zero for robots done before it), ``mask`` (the robots that act next),
    ``done``, ``terminated``, ``truncated`` (a robot's flags at the step it finishes, and all
    True at every later step).

    Args:
        envs: The worlds (``check_worlds``); ``envs[i].agents`` and ``envs[i].world`` follow
            the steps, as their own ``step`` would leave them.
        shaping: ``k > 0`` adds ``k * (d_before - d_after)`` to a live robot's reward, ``d``
            the Manhattan distance to its goal (see ``BatchedGridEnv``); default 0.
        observe: False: ``step`` builds no observations (``obs`` is then left as each
            world's reset filled it, but for the zeroed rows of robots that finish), for
            methods that read none.
    """

    def __init__(
        self, envs: Sequence[MultiRobotGridEnv], shaping: float = 0.0, observe: bool = True
    ) -> None:
        envs = list(envs)
        check_worlds(envs)
        if shaping < 0:
            raise ValueError(f"shaping={shaping}: give 0 (none) or a positive weight")
        self.envs = envs
        self.shaping = float(shaping)
        self.observe = bool(observe)
        self.num_worlds = w = len(envs)
        first = envs[0]
        self.num_robots = n = len(first.possible_agents)
        self.obs_shape = tuple(first.observation_space(first.possible_agents[0]).shape)
        config = first.config
        self._max_steps = config.max_steps
        self._reward_kind = config.reward
        #: Relative actions (0 forward .. 4 wait) rather than absolute ones.
        self.relative = config.action_set == "relative"
        self._needs_relative = config.reward in ("paper", "paper_astar")
        self._lifelong = config.on_goal == "next"
        self._classical = config.on_goal == "nothing"
        self._names = list(first.possible_agents)
        # The builder every world's env makes for itself (the same observations).
        self._observer = ObservationBuilder(
            config.view,
            config.view_radius,
            config.action_set == "relative",
            config.guidance != "none",
        )
        self.obs = np.zeros((w, n, *self.obs_shape), dtype=np.uint8)
        self._obs_filled = np.zeros((w, n), dtype=bool)
        self.mask = np.zeros((w, n), dtype=bool)
        self.done = np.zeros((w, n), dtype=bool)
        self.terminated = np.zeros((w, n), dtype=bool)
        self.truncated = np.zeros((w, n), dtype=bool)
        # Per-step scratch for the vectorised reward call.
        self._prev_positions = np.zeros((w, n, 2), dtype=np.int64)
        self._optimal: np.ndarray | None = None  # dtype taken from the first scenario
        #: The worlds' state (made at the first reset: the map's size).
        self.stack: StackedWorlds | None = None

    @property
    def observations(self) -> np.ndarray:
        """``obs``: the current observations (read them before the next step)."""
        return self.obs

    @property
    def live(self) -> np.ndarray:
        """``mask``: the robots that act from the current state."""
        return self.mask

    def reset_world(
        self, i: int, seed: int | None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start a new episode in world ``i``, as ``envs[i].reset(seed=seed,
        options=options)`` does (its return value; ``seed`` None continues its sequence)."""
        env = self.envs[i]
        observations, infos = env.reset(seed=seed, options=options)
        obs = self.obs[i]
        for k, name in enumerate(self._names):
            obs[k] = observations[name]
        self._obs_filled[i] = True
        self.mask[i] = True
        self.done[i] = False
        self.terminated[i] = False
        self.truncated[i] = False
        world = env.world
        if self.stack is None:
            self.stack = StackedWorlds(
                env.config, self.num_worlds, world.height, world.width, self.num_robots
            )
        self.stack.bind(i, world)  # the world's arrays become views of the stack's row i
        optimal = world.scenario.optimal_lengths
        if self._optimal is None:
            self._optimal = np.zeros((self.num_worlds, self.num_robots), dtype=optimal.dtype)
        self._optimal[i] = optimal
        return observations, infos

    def step(self, actions: np.ndarray) -> np.ndarray:
        """One step of every world from ``int64 [W, n]`` actions (those of robots not live are
        ignored): the rewards, ``float64 [W, n]`` (0 for robots not live). The arrays and the
        worlds' envs (``agents``, ``world``) then hold the new state, as each env's own
        ``step`` leaves it. A world with no live robot is not stepped."""
        actions = np.asarray(actions).reshape(self.num_worlds, self.num_robots)
        acting = self.mask  # live at the start of the step (== every world's world.live)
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
        stack, envs = self.stack, self.envs
        headings = stack.headings  # the worlds' own (views)
        if self.relative:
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

        prev_positions, obs = self._prev_positions, self.obs
        for i, env in enumerate(envs):
            if env.world is not stack.worlds[i]:
                raise RuntimeError(
                    f"world {i} was reset outside BatchedGridEnv (envs[{i}].reset()): reset "
                    "through the batched env instead (env.reset(), a '_reset' entry, or "
                    "reset_world)"
                )
        active = acting.copy()  # robots live at the start of the step
        stepping = active.any(axis=1)  # a world whose episode is over is not stepped
        prev_positions[...] = stack.positions
        if self._lifelong:
            # As MultiRobotGridEnv.step: arrivals are scored on the goal reached (the step
            # replaces it), its bound and the steps since its issue.
            goals, lengths = stack.goals.copy(), stack.goal_lb.copy()
            issued = stack.goal_issued.copy()
        if self._classical:
            # As MultiRobotGridEnv.step: a step off the goal takes back the arrival.
            was_on, arrived_at = stack.reached.copy(), stack.arrival_t.copy()
        stack.step(directions, stepping)
        positions, steps = stack.positions, stack.steps
        reached, collision = stack.step_reached, stack.collision
        live = stack.live  # the worlds' own flags (views): after the step, before time-outs
        max_steps, names = self._max_steps, self._names
        stepped = np.flatnonzero(stepping).tolist()
        out_of_time = [i for i in stepped if stack.worlds[i].t >= max_steps]
        # Observations of the robots live at the start of the step (as env.step gives).
        if self.observe:
            self._observer.build_stacked(stack, active, obs)

        # The end of MultiRobotGridEnv.step, over all worlds at once.
        terminated = (
            (active & ~live) if self._lifelong or self._classical else reached | (active & ~live)
        )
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
            *(
                ((was_on & ~stack.reached).reshape(-1), arrived_at.reshape(-1))
                if self._classical
                else ()
            ),
        ).reshape(active.shape)
        if self.shaping:
            # Potential-based shaping, -k * (Manhattan distance to the goal): see Arguments.
            before = np.abs(prev_positions - goals).sum(axis=-1)
            after = np.abs(positions - goals).sum(axis=-1)
            reward = reward + self.shaping * (before - after)
        reward = np.where(active, reward, 0.0)  # float64, as the env's own step gives them

        # In place: the arrays are the same objects for good (``BatchedGridEnv`` reads them).
        padded = ~active
        np.bitwise_or(terminated, padded, out=self.terminated)
        np.bitwise_or(truncated, padded, out=self.truncated)
        np.bitwise_or(self.terminated, self.truncated, out=self.done)
        self.mask[:] = live
        return reward
