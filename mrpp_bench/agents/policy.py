"""A trained DQN as a method: ``dqn:PATH`` in ``eval``, ``play``, ``record`` and ``figure``."""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mrpp_bench.agents.checkpoint import (
    CheckpointError,
    EnvSignature,
    SeedSplit,
    fix_flags,
    load_checkpoint,
    observation_flags,
)
from mrpp_bench.agents.inference import FirstLayerCache
from mrpp_bench.agents.qnet import MultiRobotQNet
from mrpp_bench.baselines.base import Policy
from mrpp_bench.baselines.shield import PIBTShield
from mrpp_bench.core.observation import as_unit_float


def build_qnet(checkpoint_or_config: Any, signature: EnvSignature) -> MultiRobotQNet:
    """The Q network a ``NetworkConfig`` describes, for an env of ``signature``."""
    network = getattr(checkpoint_or_config, "network", checkpoint_or_config)
    return MultiRobotQNet(
        n_robots=signature.num_robots,
        share_params=network.share_params,
        in_shape=signature.observation_shape,
        num_actions=signature.num_actions,
        channels=network.channels,
        hidden=network.hidden,
        pool=network.pool,
    )


class DQNPolicy(Policy):
    """Acts with a Q network: all live robots of a step in one forward pass (one per robot's
    network for per-robot checkpoints).

    Build it from a checkpoint with ``DQNPolicy.load(path)``; training evaluates the network
    it is training by passing it directly.

    Args:
        qnet: The Q network.
        signature: The env it was trained for (checked at every ``reset``).
        epsilon: Exploration while acting: 0 (greedy, the default) or e.g. 0.05 (the Atari
            evaluation protocol), drawn from a generator seeded by ``reset``'s seed.
        name: The method's name in results.
        source: Where the network came from, for messages.
        shield: ``"none"`` (the default: the robots' own choices, collisions included) or
            ``"pibt"``: the robots' Q values rank their actions and one PIBT step picks
            collision-free actions in that order (``mrpp_bench.baselines.shield``, CS-PIBT);
            an exploring robot's drawn action ranks first.

    After each ``act``, ``q_values[agent]`` holds the robot's Q values (for recordings).
    """

    def __init__(
        self,
        qnet: MultiRobotQNet,
        signature: EnvSignature,
        epsilon: float = 0.0,
        name: str = "dqn",
        source: str | Path = "the network",
        shield: str = "none",
    ) -> None:
        super().__init__()
        if not 0.0 <= float(epsilon) <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon!r}")
        if shield not in SHIELDS:
            raise ValueError(f"shield={shield!r}: give one of {', '.join(SHIELDS)}")
        if shield != "none" and signature.num_actions != 5:
            raise ValueError(
                f"shield={shield!r} needs the env's 5 actions; {source} has "
                f"{signature.num_actions}: play it without a shield"
            )
        self.shield = shield
        self._shield: PIBTShield | None = None
        self.qnet = qnet
        self.signature = signature
        self.epsilon = float(epsilon)
        self.name = name
        self.source = source
        self.q_values: dict[str, np.ndarray] = {}
        #: The overrides of the env it was trained on (its id is ``signature.env_id``).
        self.env_overrides: dict[str, Any] = {}
        #: Inference copies of the network (``load`` sets them: its weights never change).
        self._frozen_nets: list[torch.nn.Module] | None = None
        #: ``act_stacked``'s first-layer caches, one per (network, slot count), shared by forks.
        self._first_layers: dict[tuple[int, int], FirstLayerCache | None] = {}
        #: The observation channels that stay fixed through an episode (``reset``): static
        #: obstacles and guidance in a global view; None for a local view (they move with it).
        self._fixed_channels: tuple[int, ...] | None = None

    @classmethod
    def load(cls, path: str | Path, epsilon: float = 0.0, shield: str = "none") -> DQNPolicy:
        """The policy of a checkpoint written by ``mrpp-bench train``.

        Raises:
            CheckpointError: for a missing, damaged or foreign file.
            ValueError: for a bad ``epsilon`` or ``shield``.
        """
        checkpoint = load_checkpoint(path)
        qnet = build_qnet(checkpoint.config, checkpoint.signature)
        try:
            qnet.load_state_dict(checkpoint.state_dict)
        except RuntimeError as err:
            raise CheckpointError(f"checkpoint {path} does not fit its network: {err}") from err
        qnet.eval()
        options = ([f"eps={epsilon:g}"] if epsilon else []) + (
            [f"shield={shield}"] if shield != "none" else []
        )
        name = f"dqn:{Path(path).name}" + ("@" + ",".join(options) if options else "")
        policy = cls(qnet, checkpoint.signature, epsilon, name, path, shield)
        policy._frozen_nets = qnet.robot_networks()
        policy.env_overrides = dict(checkpoint.env_overrides)
        #: The seeds its training and selection used (``eval`` refuses them by default).
        policy.seed_split = SeedSplit.of(checkpoint.config)
        return policy

    def reset(
        self,
        env: Any,
        observations: dict[str, Any],
        infos: dict[str, dict],
        seed: int | None = None,
    ) -> None:
        super().reset(env, observations, infos, seed)
        here = EnvSignature.of(env)
        shared = self.any_robot_count
        if self.signature.mismatch(here, shared):  # the fixing flags only when there is a fix
            fix = fix_flags(self.signature.env_id, self.env_overrides, env)
            fix_here = observation_flags(self.signature, self.env_overrides, env, shared)
            self.signature.check_matches(here, self.source, fix, shared, fix_here)
        self._agents = list(env.unwrapped.possible_agents)
        self._index = {agent: k for k, agent in enumerate(self._agents)}
        self._rng = np.random.default_rng(seed)
        self.q_values = {}
        self._fixed_channels = _fixed_channels(env.unwrapped)
        if self.shield == "pibt":
            unwrapped = env.unwrapped
            relative = unwrapped.config.action_set == "relative"
            self._shield = PIBTShield(unwrapped.world, relative)

    @property
    def any_robot_count(self) -> bool:
        """True for a network shared by the robots: it acts for any number of them (trained
        with 16, played with 4 or 64: the generalisation tables of learned MAPF papers)."""
        return bool(self.qnet.share_params)

    def fork(self) -> DQNPolicy:
        """A policy that shares this one's network (and settings) with its own episode state;
        ``act_together`` serves many of them with one forward pass."""
        twin = DQNPolicy(
            self.qnet, self.signature, self.epsilon, self.name, self.source, self.shield
        )
        twin._frozen_nets = self._frozen_nets
        twin._first_layers = self._first_layers
        twin.env_overrides = self.env_overrides
        return twin

    def _rows(self, observations: dict[str, Any], agents: Sequence[str]) -> np.ndarray:
        # One row per robot of the env (the network's robot axis); finished robots stay zero.
        rows = np.zeros((len(self._agents), *self.signature.observation_shape), np.float32)
        for agent in agents:
            rows[self._index[agent]] = as_unit_float(observations[agent])
        return rows

    def _choose(self, q: np.ndarray, live: Sequence[str]) -> dict[str, int]:
        self.q_values = {agent: q[self._index[agent]] for agent in live}
        robots = np.array([self._index[agent] for agent in live], dtype=np.int64)
        actions = self._decide(q, robots)
        return {agent: int(actions[self._index[agent]]) for agent in live}

    def _decide(self, q: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """``int64 (n,)`` actions from ``(n, A)`` Q values for the live ``robots`` (in index
        order; 0 for the others): greedy, then each live robot explores with probability
        ``epsilon`` (a uniform draw from this policy's generator), then the shield if any, with
        an exploring robot's draw ranked first."""
        actions = np.zeros(len(q), dtype=np.int64)
        actions[robots] = q[robots].argmax(axis=-1)
        explorers = np.zeros(0, dtype=np.int64)
        if self.epsilon > 0.0 and len(robots):
            explore = self._rng.random(len(robots)) < self.epsilon
            draws = self._rng.integers(0, self.signature.num_actions, len(robots))
            explorers = robots[explore]
            actions[explorers] = draws[explore]
        if self._shield is not None and len(robots):
            scores = q.astype(np.float64)
            scores[explorers, actions[explorers]] = np.inf
            actions = self._shield.actions(scores)
        return actions

    @torch.no_grad()
    def q_of(self, observations: dict[str, Any]) -> dict[str, np.ndarray]:
        """Q values of the robots in ``observations`` (one forward pass)."""
        if self.any_robot_count:  # one robot a row: any robot count goes
            agents = list(observations)
            rows = np.stack([as_unit_float(observations[agent]) for agent in agents])
            q = self.qnet(torch.from_numpy(rows)[:, None])[:, 0]
            return {agent: q[k].numpy() for k, agent in enumerate(agents)}
        q = self.qnet(torch.from_numpy(self._rows(observations, list(observations))[None]))
        return {agent: q[0, self._index[agent]].numpy() for agent in observations}

    def act(self, observations: dict[str, Any], infos: dict[str, dict]) -> dict[str, int]:
        return self.act_together([self], [observations])[0]

    @staticmethod
    @torch.inference_mode()
    def act_together(
        policies: Sequence[DQNPolicy], observations: Sequence[dict[str, Any]]
    ) -> list[dict[str, int]]:
        """Actions of many episodes at once: every live robot of every episode in one forward
        pass. ``policies`` share one network (``fork``), each reset on its own env; each
        explores with its own generator, so an episode's actions do not depend on which
        others it is batched with (its Q values may differ in the last float bits: batched
        convolutions round differently, which can flip an exact tie).

        A policy from ``load`` (weights that never change) runs only the live robots' rows
        through stand-alone ``channels_last`` copies of its network(s); one built on a
        network being trained runs the network itself.
        """
        if not policies:
            return []
        qnet = policies[0].qnet
        if any(p.qnet is not qnet for p in policies):
            raise ValueError("act_together needs policies that share one network (use fork())")
        live = [list(p.env.agents) for p in policies]
        nets = policies[0]._frozen_nets
        if nets is None:
            batch = np.stack(
                [p._rows(o, a) for p, o, a in zip(policies, observations, live, strict=True)]
            )
            q = qnet(torch.from_numpy(batch)).numpy()
            return [p._choose(q[k], live[k]) for k, p in enumerate(policies)]
        n_robots, num_actions = len(policies[0]._agents), policies[0].signature.num_actions
        q = np.zeros((len(policies), n_robots, num_actions), np.float32)
        # Rows grouped by network: all live robots at once when shared, robot k's rows else.
        groups: list[list[tuple[int, int]]] = [[] for _ in nets]
        for k, (p, agents) in enumerate(zip(policies, live, strict=True)):
            for agent in agents:
                robot = p._index[agent]
                groups[0 if len(nets) == 1 else robot].append((k, robot))
        for net, group in zip(nets, groups, strict=True):
            if not group:
                continue
            rows = as_unit_float(
                np.stack([observations[k][policies[k]._agents[r]] for k, r in group])
            )
            x = torch.from_numpy(rows).contiguous(memory_format=torch.channels_last)
            values = net(x).numpy()
            for (k, robot), value in zip(group, values, strict=True):
                q[k, robot] = value
        return [p._choose(q[k], live[k]) for k, p in enumerate(policies)]

    def _first_layer(self, k: int, net: torch.nn.Module, slots: int) -> FirstLayerCache | None:
        """The first-layer cache of frozen network ``k`` for ``slots`` slots (None where it
        does not apply: ``FirstLayerCache.applies``)."""
        key = (k, slots)
        if key not in self._first_layers:
            usable = FirstLayerCache.applies(net, slots)
            fixed = self._fixed_channels or ()
            self._first_layers[key] = FirstLayerCache(net, fixed, slots) if usable else None
        return self._first_layers[key]

    @staticmethod
    @torch.inference_mode()
    def act_stacked(
        policies: Sequence[DQNPolicy], observations: np.ndarray, live: np.ndarray
    ) -> np.ndarray:
        """``act_together`` on stacked arrays (``BatchedGridEnv``'s, as
        ``mrpp_bench.rollout.play_lockstep`` plays evaluations): ``int64 [W, n]`` actions (0
        for robots not live) from ``uint8 [W, n, C, H, W]`` 0/1 observations and the ``bool
        [W, n]`` live mask, ``policies[k]`` world ``k``'s (``fork``), reset on its env. The
        same choices as ``act_together``: greedy over the same network copies, then each
        world's exploration drawn from its own generator for its live robots in index order.
        """
        qnet = policies[0].qnet
        if any(p.qnet is not qnet for p in policies):
            raise ValueError("act_stacked needs policies that share one network (use fork())")
        worlds, n = live.shape
        num_actions = policies[0].signature.num_actions
        nets = policies[0]._frozen_nets
        if nets is None:  # a network being trained: the whole stack through it
            q = qnet(torch.from_numpy(observations)).numpy()
        else:
            q = np.zeros((worlds, n, num_actions), np.float32)
            # The networks cast the 0/1 bytes to float themselves.
            fixed = policies[0]._fixed_channels
            slots = np.arange(worlds * n, dtype=np.int64).reshape(worlds, n)
            for k, net in enumerate(nets):
                rows = live if len(nets) == 1 else live * (np.arange(n) == k)
                if not rows.any():
                    continue
                first = policies[0]._first_layer(k, net, worlds * n) if fixed else None
                if first is None:
                    values = net(torch.from_numpy(observations[rows])).numpy()
                else:
                    values = first.q_values(observations[rows], slots[rows])
                q[rows] = values
        if all(p.epsilon == 0.0 and p._shield is None for p in policies):
            # Greedy everywhere: ``_decide``'s argmax for every world at once.
            return np.where(live, q.argmax(axis=-1), 0).astype(np.int64)
        actions = np.zeros((worlds, n), dtype=np.int64)
        for k, policy in enumerate(policies):
            actions[k] = policy._decide(q[k], np.flatnonzero(live[k]))
        return actions


def _fixed_channels(env: Any) -> tuple[int, ...] | None:
    """The channels of ``env``'s observations that stay fixed while an episode lasts (static
    obstacles, and guidance while a goal stays), or None where none do (a local view)."""
    observer = getattr(env, "_observer", None)
    if observer is None or observer.local:
        return None
    return (0, *range(observer.base_channels, observer.num_channels))


#: The ``shield`` options of ``DQNPolicy`` (``dqn:PATH@shield=pibt``).
SHIELDS = ("none", "pibt")


def parse_dqn_method(spec: str) -> DQNPolicy:
    """``dqn:PATH``, with options after ``@`` separated by commas: ``eps=E`` (seeded
    exploration, e.g. ``dqn:PATH@eps=0.05``) and ``shield=pibt`` (collision-free actions
    from the Q values' ranking, e.g. ``dqn:PATH@shield=pibt`` or ``dqn:PATH@eps=0.05,shield=pibt``).

    Raises:
        ValueError: for a spec without a path, an unknown option or a bad value.
    """
    body = spec.removeprefix("dqn:")
    if not body or body == spec:
        raise ValueError(
            f"method {spec!r}: give the checkpoint as dqn:PATH (e.g. dqn:checkpoints/x.pt)"
        )
    path, at, given = body.partition("@")
    if not path:
        raise ValueError(
            f"method {spec!r}: dqn: needs a checkpoint path before @ (e.g. dqn:checkpoints/x.pt)"
        )
    if at and not given.strip():
        raise ValueError(f"method {spec!r}: nothing after @; drop the @ or give an option")
    options = {"eps": "0", "shield": "none"}
    seen: set[str] = set()
    usage = (
        "options are eps=E and shield=pibt, comma separated after @ (e.g. "
        f"dqn:{path}@eps=0.05 or dqn:{path}@eps=0.05,shield=pibt)"
    )
    for option in given.split(",") if given else []:
        key, equals, value = (part.strip() for part in option.partition("="))
        if key in options and not equals:
            example = "shield=pibt" if key == "shield" else "eps=0.05"
            raise ValueError(f"method {spec!r}: {key} needs a value, e.g. {example}")
        if key not in options or not equals:
            close = difflib.get_close_matches(key, list(options), n=1)
            hint = f" (did you mean {close[0]}?)" if close and close[0] != key else ""
            raise ValueError(f"method {spec!r}: {usage}; got {option.strip()!r}{hint}")
        if key in seen:
            raise ValueError(f"method {spec!r}: {key} is given twice; give it once")
        if "@" in value:
            raise ValueError(f"method {spec!r}: {usage}; separate options with commas, not @")
        seen.add(key)
        options[key] = value
    try:
        epsilon = float(options["eps"])
    except ValueError as err:
        raise ValueError(f"method {spec!r}: eps must be a number, got {options['eps']!r}") from err
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"method {spec!r}: eps must be within [0, 1], got {epsilon:g}")
    if options["shield"] not in SHIELDS:
        close = difflib.get_close_matches(options["shield"], SHIELDS, n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ValueError(
            f"method {spec!r}: shield must be one of {', '.join(SHIELDS)} (none: no shield), "
            f"got {options['shield']!r}{hint}"
        )
    return DQNPolicy.load(path, epsilon=epsilon, shield=options["shield"])
