"""The PettingZoo Parallel-API environment of mrpp-bench."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from mrpp_bench.core.config import ConfigError, EnvConfig
from mrpp_bench.core.observation import ObservationBuilder, build_state
from mrpp_bench.core.rewards import compute_rewards
from mrpp_bench.core.scenario import (
    load_fixed_map,
    load_scen_cells,
    map_for_seed,
    sample_scenario,
)
from mrpp_bench.core.world import (
    COLLISION_KINDS,
    DIRECTION_NAMES,
    NO_COLLISION,
    OBSTACLE,
    ROBOT,
    STAY,
    WALL,
    World,
    direction_to_relative,
    relative_to_direction,
)
from mrpp_bench.envs.rendering import CELL_PX, ROBOT_PALETTE, paint_frame

#: Names of the ``info["heading"]`` codes (0 up, 1 down, 2 left, 3 right).
HEADING_NAMES = DIRECTION_NAMES
#: Info codes exported with the env (``info["collided"]`` is one of these).
__all__ = [
    "COLLISION_KINDS",
    "HEADING_NAMES",
    "NO_COLLISION",
    "OBSTACLE",
    "ROBOT",
    "ROBOT_PALETTE",
    "WALL",
    "MultiRobotGridEnv",
]

NUM_ACTIONS = 5
#: Symbols of the text frame for what is not a robot (``render_mode="ansi"`` or ``"human"``).
MAP_SYMBOLS: dict[str, str] = {
    ".": "free",
    "#": "wall",
    "o": "moving obstacle",
    "G": "goal",
}
_SYMBOL_ALPHABET = "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
#: Robot ``i`` is drawn ``ROBOT_SYMBOLS[i]``: digits, then letters, map symbols skipped (60).
ROBOT_SYMBOLS = "".join(ch for ch in _SYMBOL_ALPHABET if ch not in MAP_SYMBOLS)
#: Robots past the last of ``ROBOT_SYMBOLS`` (``robot_60`` on) are all drawn with this.
OVERFLOW_ROBOT_SYMBOL = "*"
#: The last line of every text frame.
LEGEND = (
    "legend: "
    + "  ".join(f"{symbol} {name}" for symbol, name in MAP_SYMBOLS.items())
    + "  0-9a-zA-Z robot_i is the i-th symbol ("
    + " ".join(ch for ch in _SYMBOL_ALPHABET if ch in MAP_SYMBOLS)
    + f" skipped), {OVERFLOW_ROBOT_SYMBOL} from robot_{len(ROBOT_SYMBOLS)}"
)


class MultiRobotGridEnv(ParallelEnv):
    """Robots on a grid with static and moving obstacles, each heading for its goal.

    The world rules are in ``docs/rules.md`` (and ``mrpp_bench.core.world``). Agents are
    ``robot_0 .. robot_{n-1}``; a robot leaves ``agents`` when it is terminated or truncated.

    Observation:
        ``Box(0, 1, (C, H, W), float32)`` per robot (``observation_dtype="uint8"``: the
        same images as ``Box(0, 255, (C, H, W), uint8)``, 0/255). Channels, in order: 0 static
        obstacles, 1 moving obstacles, 2 other robots, 3 self, 4 own goal, and with
        ``action_set="relative"`` 5 the cell ahead; ``guidance="cost_to_go"`` (default
        ``"none"``) appends four channels, the free cells from which a step up, down, left or
        right brings the robot one step closer to its own goal on the static map (DHC's
        heuristic channels; 0 outside the map). ``view="global"`` shows the whole map;
        ``view="local"`` a ``(C, 2r+1, 2r+1)`` crop centred on the robot, outside-the-map
        reading as a static obstacle and a goal outside the crop drawn on the nearest border
        cell. ``state()`` is ``(4, H, W)``: static obstacles, moving obstacles, robots, goals
        of live robots.

    Action:
        ``Discrete(5)`` per robot. ``absolute``: 0 stay, 1 up, 2 down, 3 left, 4 right.
        ``relative``: 0 forward, 1 turn left and move, 2 turn right and move, 3 turn back and
        move, 4 wait. A robot's heading is the direction of its last attempted move (it turns
        even when the move is blocked); it starts towards the goal along the axis with the larger
        remaining distance, ties vertical. Actions must be ints (Python or numpy integer, or a
        one-element integer array) in ``[0, 5)`` and every live robot needs one; actions for
        robots that are already done are ignored; unknown agent names raise ``KeyError``.

    Reward:
        ``paper`` (the study's Algorithm 1): +0.2 if the Euclidean distance to the goal shrank,
        else -0.2; then +0.1 forward, -0.1 turn, -0.2 back or wait (absolute moves are read
        relative to the heading); then -10 on a collision, else +100 on arrival.
        ``paper_astar``: the same with arrival worth ``100 * min(1, L*/T)`` (L* the robot's A*
        length from its start, T its steps). ``sparse``: +1 on arrival, else 0. Lifelong
        (``on_goal="next"``): every arrival scores; ``paper_astar`` takes L as the goal's lower
        bound and T as the steps since its issue. Classical MAPF (``on_goal="nothing"``): a
        step off the goal takes back the arrival's reward (``sparse``: -1), so goal rewards
        sum to one arrival's worth when a robot ends on its goal and to 0 when not.

    Episode end:
        A robot is terminated when it reaches its goal (``on_goal="remove"`` takes it off the grid,
        ``"stay"`` leaves it as an obstacle for good) or, with ``collision="terminate"``, when it
        collides. With ``on_goal="nothing"`` (classical MAPF, the ``*MAPF-*-v1`` ids) an arrival
        ends nothing: a robot on its goal is live and may step off to let another pass and come
        back; at the end of the first step where every robot stands on its goal, all are terminated
        at once (solved); ``info["reached"]`` is "on its goal now" and a robot's cost is its latest
        arrival (``docs/rules.md#classical-mapf``). With ``on_goal="next"`` (lifelong) an arrival
        ends nothing: the robot gets its next goal at once (from its own stream, seeded by the reset
        seed and never by the actions: ``docs/rules.md#lifelong``) and every robot runs until
        truncation (or, with ``collision="terminate"``, until it collides). All live robots are
        truncated after ``max_steps`` steps. Under ``remove`` and ``stay`` robots finish at
        different times. Once ``agents`` is empty, ``step()`` returns five empty dicts (as
        PettingZoo's own wrappers do) until the next ``reset()``; ``step()`` before any ``reset()``
        raises ``RuntimeError``. A robot whose start is its goal (only a ``.scen`` file can give
        one; generated scenarios never do) is live after ``reset()`` like any other and is done at
        the end of its first step if it stays (arrival 0 in the metrics, the MAPF cost); if it moves
        off, it has to come back.

    Rendering:
        ``"ansi"`` returns the text frame: a header line, one line per map row (``.`` free,
        ``#`` wall, ``o`` moving obstacle, ``G`` goal of a robot still on its way, robot ``i`` as
        ``ROBOT_SYMBOLS[i]``: ``0-9a-zA-Z`` without ``o`` and ``G``, ``*`` for ``robot_60`` on)
        and a legend line. ``"human"`` prints that frame and returns ``None``. ``"rgb_array"``
        draws 8 px per cell (``mrpp_bench.envs.rendering``): free cells white, walls grey,
        moving obstacles black discs, robot ``i`` a square in ``ROBOT_PALETTE[i % 187]``
        (colorcet's Glasbey colours, none grey or light) and the goal of each robot still on its
        way an outlined square in the robot's colour (a shared goal outlined in the
        lowest-indexed robot's). ``mrpp-bench record -o episode.gif`` animates these frames
        with a legend and the methods side by side.

    Vectorise with SuperSuit (3.11)::

        env = supersuit.black_death_v3(mrpp_bench.make("mrpp/Random-16x16-4r-v0"))
        vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
        vec = supersuit.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="gymnasium")

    TorchRL (0.15): robots finish at different times, so the episode must not end when the first
    robot does (``done_on_any=False``, which needs ``use_mask=True``); the default group map puts
    every robot in one group named ``"robot"`` (the key every part of the suite uses), with
    integer actions::

        env = torchrl.envs.PettingZooWrapper(
            mrpp_bench.make("mrpp/PaperStatic-v0"),
            use_mask=True,
            categorical_actions=True,
            done_on_any=False,
        )

    ``mrpp_bench.envs.torchrl_env.BatchedGridEnv`` gives the same transitions for many worlds
    at once; ``docs/adapters.md`` has SB3, SuperSuit and TorchRL PPO examples.

    Arguments:
        config: An ``EnvConfig`` (defaults to ``EnvConfig()``), see its docstring for fields.
        render_mode: ``None``, ``"ansi"`` (text), ``"human"`` (prints the text) or
            ``"rgb_array"`` (8 px per cell).
        **overrides: Config fields to change, e.g. ``num_robots=8``.

    Registered configurations (``mrpp-bench envs`` lists every id; presets in
    ``mrpp_bench.envs.presets``):

    ======================================  =========================================  ========
    id                                      map                                        robots
    ======================================  =========================================  ========
    ``mrpp/PaperStatic-v0`` (Dynamic, Open)  the study's 32x32 blocks, shared goal        4
    ``mrpp/Random-{S}x{S}-{N}r-v0``          density 0.2, S in 16, 32, 64               4-64
    ``mrpp/Moving-{S}x{S}-{N}r-v0``          as Random, plus S/8 moving obstacles       4-64
    ``mrpp/Maze-31x31-{N}r-v0``              perfect maze, corridors 2 wide             32-128
    ``mrpp/Rooms-33x33-{N}r-v0``             4x4 rooms of 7x7, doors 1 wide             64-192
    ``mrpp/Warehouse-48x64-{N}r-v0``         shelves and aisles, side bands as ends     64-256
    ``mrpp/Dense-32x32-{N}r-v0``             density 0.3, largest component only        32-160
    ``mrpp/{Family}Moving-...``              a hard id plus W/8 moving obstacles        as it
    ``mrpp/{Family}MAPF-...-v1``             a hard id, classical ``on_goal="nothing"``  as it
    ``mrpp/{Family}MAPF-...-v0``             the same with ``on_goal="stay"`` (parking)  as it
    ``mrpp/LifelongWarehouse-64x64-{N}r-v0``  lifelong (``on_goal="next"``), goals in bands  32-256
    ``mrpp/LifelongRandom-32x32-{N}r-v0``     lifelong, density 0.2, largest component    16-128
    ``mrpp/LifelongRooms-33x33-{N}r-v0``      lifelong, 4x4 rooms of 7x7                  16-128
    ``mrpp/Lifelong{Family}Moving-...``       a lifelong id plus W/8 moving obstacles      as it
    ``mrpp/MovingAI-v1``                     a MovingAI ``.map`` (``map_path=``), classical  4
    ``mrpp/MovingAI-v0``                     the same with ``on_goal="remove"``          4
    ======================================  =========================================  ========

    ``info[agent]`` holds numbers only (so TorchRL's ``PettingZooWrapper`` can make tensors of
    them): ``cell``, ``goal`` (``(row, col)`` int tuples), ``heading`` (int code: 0 up, 1 down,
    2 left, 3 right; names in ``HEADING_NAMES``), ``steps``, ``optimal_length`` (L*),
    ``collided`` (int code: 0 none, 1 wall, 2 obstacle, 3 robot; names in ``COLLISION_KINDS``,
    constants ``NO_COLLISION``, ``WALL``, ``OBSTACLE``, ``ROBOT``) and ``reached`` (bool).
    Lifelong envs add ``goals_reached`` (arrivals so far) and ``goal_issued`` (the step the
    current goal was issued); their ``optimal_length`` is the current goal's lower bound.

    Version history:
        v0: first release (mrpp-bench 0.1). The rules are unchanged since, so the ids stay
        ``-v0``; what changed for users in mrpp-bench 0.2 is the interface around them:

        - infos hold numbers only: ``heading`` and ``collided`` are int codes (were the strings
          ``"up"``, ... and ``None``/``"wall"``/``"obstacle"``/``"robot"``; names in
          ``HEADING_NAMES`` and ``COLLISION_KINDS``);
        - ``step()`` once ``agents`` is empty returns five empty dicts (raised
          ``RuntimeError`` before);
        - ``render_mode="human"`` prints the text frame (was not supported);
        - ``reset(seed=run, options={"map_seed": m})`` separates the map from the run
          (mrpp-bench 0.3; a reset without the option is unchanged);
        - ``env.config`` of an ``ascii`` or ``movingai`` map carries the map's own
          ``height`` and ``width`` (was the unused 32x32 default), and setting ``height`` or
          ``width`` there is an error, as is any other field the config does not read when set
          to anything but its default.

        mrpp-bench 0.4 adds the hard families (``Maze``, ``Rooms``, ``Warehouse``, ``Dense``
        with their ``Moving`` and ``MAPF`` variants, all ``-v0``) and the ``maze``,
        ``warehouse`` and ``rooms`` map kinds; the earlier ids and their configs' hashes are
        unchanged.

        mrpp-bench 0.5 adds ``on_goal="next"`` (lifelong) and the ``Lifelong*`` ids (``-v0``,
        new); the rules of every earlier id are unchanged (``info`` of the other ids keeps its
        keys; ``optimal_length`` there is still ``L*``).

        mrpp-bench 0.6 changes no rule: it adds ``observation_dtype="uint8"`` (default
        ``"float32"``, so every config hash is unchanged), and ``rgb_array`` draws with the
        new palette (187 Glasbey colours, goals as outlined squares, moving obstacles as black
        discs; was 8 colours cycled and goals as lighter squares).

        mrpp-bench 0.7 changes no rule: it adds ``guidance="cost_to_go"`` (default
        ``"none"``, so every config hash and observation is unchanged).

        v1 (mrpp-bench 0.8): ``on_goal="nothing"``, classical MAPF as the field defines it
        (MovingAI, the LaCAM, CBS and PIBT papers, pymapf, POGEMA's ``on_target="nothing"``).
        The ``*MAPF-*`` ids move to it as ``-v1``. Their ``-v0`` stays registered, unchanged,
        for the results made with it: there (``on_goal="stay"``, parking) a robot's first
        arrival is final, which no published MAPF number uses, so ``-v0`` numbers do not
        compare with the field's. ``mrpp/MovingAI-v1`` is ``MovingAI-v0`` with the classical
        rule (for a ``.scen``'s instances); ``-v0`` keeps ``on_goal="remove"``. Every other id
        is unchanged.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "mrpp_v0",
        "render_modes": ["ansi", "human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 4,
    }

    def __init__(
        self, config: EnvConfig | None = None, render_mode: str | None = None, **overrides: Any
    ) -> None:
        config = config if config is not None else EnvConfig()
        if overrides:
            config = config.replace(**overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported; use one of "
                f"{self.metadata['render_modes']} or None"
            )
        self.config = config
        self.render_mode = render_mode
        #: The registered id this env was made from (set by ``make``), else None.
        self.env_id: str | None = None
        self._fixed_map = load_fixed_map(config)
        self._seeded_map: tuple[int, Any] | None = None  # (map seed, its map): runs reuse it
        self._scen_cells = load_scen_cells(config)
        if self._fixed_map is not None:
            self.map_height, self.map_width = self._fixed_map.shape
            # The resolved config carries the map's real size (results metadata, hashes).
            # dataclasses.replace, not config.replace: height/width are not overridable here.
            config = dataclasses.replace(config, height=self.map_height, width=self.map_width)
            self.config = config
        else:
            self.map_height, self.map_width = config.height, config.width
        self.possible_agents = [f"robot_{i}" for i in range(config.num_robots)]
        self.agents: list[str] = []
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self._observer = ObservationBuilder(
            config.view,
            config.view_radius,
            config.action_set == "relative",
            config.guidance != "none",
        )
        obs_shape = self._observer.shape(self.map_height, self.map_width)
        self._bytes = config.observation_dtype == "uint8"
        high, dtype = (255, np.uint8) if self._bytes else (1.0, np.float32)
        self.observation_spaces = {
            a: spaces.Box(0, high, obs_shape, dtype=dtype) for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(NUM_ACTIONS) for a in self.possible_agents}
        self.state_space = spaces.Box(
            0.0, 1.0, (4, self.map_height, self.map_width), dtype=np.float32
        )
        self._reset_rng: np.random.Generator | None = None
        self.world: World | None = None
        self._relative = config.action_set == "relative"
        self._needs_relative = config.reward in ("paper", "paper_astar")
        self._lifelong = config.on_goal == "next"
        self._classical = config.on_goal == "nothing"

    # -- spaces -------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if agent not in self._agent_index:
            raise KeyError(
                f"unknown agent {agent!r}; this env has agents "
                f"robot_0 .. robot_{len(self.possible_agents) - 1}"
            )
        return agent

    # -- episode ------------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode. The same ``seed`` gives the same episode, bit for bit; without a
        seed the env continues the sequence of its last seed (or fresh entropy the first time).

        ``options={"map_seed": m}`` (generated maps only) separates the map from the run: the
        map is drawn from ``m`` alone (``mrpp_bench.core.scenario.map_for_seed``), the starts,
        goals and moving obstacles from ``seed`` and ``m`` together. So one map is played many
        times with new starts (the study's protocol), the same ``(seed, m)`` pair gives the same
        episode, and different maps with the same run seed get unrelated starts.

        Raises:
            ValueError: for a ``map_seed`` that is not an integer >= 0 (other option keys are
                ignored).
            ConfigError: for ``map_seed`` on an env whose map is fixed (``map_path``,
                ``map_text``).
        """
        map_seed = self._map_seed_option(options)
        if seed is not None:
            self._reset_rng = np.random.default_rng(seed)
        elif self._reset_rng is None:
            self._reset_rng = np.random.default_rng()
        scenario_seed, motion_seed = self._reset_rng.bit_generator.seed_seq.spawn(2)
        fixed_map = self._fixed_map
        if map_seed is not None:
            if self._seeded_map is None or self._seeded_map[0] != map_seed:
                self._seeded_map = (map_seed, map_for_seed(self.config, map_seed))
            fixed_map = self._seeded_map[1]
            # Starts and motion depend on the map seed too: run r of map m and of map m' differ.
            scenario_seed = np.random.SeedSequence([*scenario_seed.generate_state(4), map_seed])
            motion_seed = np.random.SeedSequence([*motion_seed.generate_state(4), map_seed])
        scenario = sample_scenario(
            self.config,
            np.random.default_rng(scenario_seed),
            fixed_map=fixed_map,
            scen_cells=self._scen_cells,
        )
        self.world = World(self.config, scenario, np.random.default_rng(motion_seed))
        self.agents = self.possible_agents[:]
        everyone = np.arange(self.config.num_robots)
        zeros = np.zeros(self.config.num_robots, dtype=np.int64)
        return self._observations(everyone), self._infos(everyone, zeros)

    def _map_seed_option(self, options: dict[str, Any] | None) -> int | None:
        # Other keys are ignored, as Gymnasium envs do (PettingZoo's API test passes one).
        map_seed = (options or {}).get("map_seed")
        if map_seed is None:
            return None
        if isinstance(map_seed, bool) or not isinstance(map_seed, int | np.integer) or map_seed < 0:
            raise ValueError(f"map_seed must be an integer >= 0, got {map_seed!r}")
        if self._fixed_map is not None:
            raise ConfigError(
                f"map_seed given, but the map of {self.config.map_kind!r} env is fixed "
                "(map_path or map_text): drop the map_seed option or use a generated-map env"
            )
        return int(map_seed)

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        world = self.world
        if world is None:
            raise RuntimeError("step() called before reset(): call env.reset(seed=...) first")
        if not self.agents:
            # The episode is over. Like PettingZoo's own wrappers, answer with empty dicts:
            # SuperSuit's vector envs step once more after the last robot is done.
            for agent in actions:
                self._check_agent(agent)
            return {}, {}, {}, {}, {}
        n = self.config.num_robots
        picked = [-1] * n
        is_live = world.live.tolist()
        index = self._agent_index
        for agent, action in actions.items():
            idx = index.get(agent)
            if idx is None:
                self._check_agent(agent)
            if is_live[idx]:
                # Plain ints in range are what most callers send: checked inline.
                if type(action) is int and 0 <= action < NUM_ACTIONS:
                    picked[idx] = action
                else:
                    picked[idx] = self._check_action(agent, action)
        chosen = np.array(picked, dtype=np.int64)
        live = world.live
        if (chosen[live] < 0).any():
            missing = [self.possible_agents[i] for i in np.flatnonzero(live & (chosen < 0))]
            raise ValueError(f"no action given for live agent(s) {missing}; send one per agent")

        headings_before = world.headings
        if self._relative:
            directions = relative_to_direction(np.maximum(chosen, 0), headings_before)
            relative_actions = chosen
        else:
            directions = np.where(chosen > 0, chosen - 1, STAY)
            relative_actions = (
                direction_to_relative(directions, headings_before) if self._needs_relative else None
            )
        prev_positions = world.positions.copy()
        if self._lifelong:
            # Arrivals are scored on the goal reached, its bound and the steps since its issue;
            # the step replaces the goals of the robots that arrive.
            goals, lengths = world.goals.copy(), world.goal_lb.copy()
            issued = world.goal_issued.copy()
        if self._classical:
            # Classical MAPF: a robot may step off its goal, which takes back its arrival.
            was_on, arrived_at = world.reached.copy(), world.arrival_t.copy()
        outcome = world.step(directions)
        active = np.flatnonzero(outcome.active)
        if self._lifelong:
            steps = world.t - issued
        else:
            goals, lengths, steps = world.goals, world.scenario.optimal_lengths, world.steps

        collided = outcome.collision > 0
        reward = compute_rewards(
            self.config.reward,
            prev_positions,
            world.positions,
            goals,
            np.maximum(relative_actions, 0) if relative_actions is not None else chosen,
            collided,
            outcome.reached,
            steps,
            lengths,
            *((was_on & ~world.reached, arrived_at) if self._classical else ()),
        )
        # A lifelong or classical robot's arrival does not end its episode (a classical one
        # ends for all robots at once, when every robot stands on its goal: world.live).
        arrived = outcome.reached if not (self._lifelong or self._classical) else False
        terminated = arrived | (outcome.active & ~world.live)
        truncated = np.zeros(n, dtype=bool)
        if world.t >= self.config.max_steps:
            truncated = outcome.active & ~terminated
            world.live[:] = False
        names = self.possible_agents
        self.agents = [names[i] for i in np.flatnonzero(world.live).tolist()]
        acted = [names[i] for i in active.tolist()]
        obs = dict(zip(acted, self._encode(self._observer.build(world, active)), strict=True))
        rewards = dict(zip(acted, reward[active].tolist(), strict=True))
        terms = dict(zip(acted, terminated[active].tolist(), strict=True))
        truncs = dict(zip(acted, truncated[active].tolist(), strict=True))
        infos = self._infos(active, outcome.collision)
        return obs, rewards, terms, truncs, infos

    def _check_action(self, agent: str, action: Any) -> int:
        # Fast path first: plain ints are what most callers send.
        if type(action) is int:
            value = action
        elif isinstance(action, np.integer):
            value = int(action)
        elif isinstance(action, np.ndarray) and action.size == 1 and action.dtype.kind in "iu":
            value = int(action.reshape(()))
        else:
            raise TypeError(
                f"action for {agent} must be an integer in [0, {NUM_ACTIONS}), "
                f"got {action!r} of type {type(action).__name__}"
            )
        if not 0 <= value < NUM_ACTIONS:
            raise ValueError(
                f"action for {agent} is {value}, outside Discrete({NUM_ACTIONS}): "
                f"use 0..{NUM_ACTIONS - 1}"
            )
        return value

    def _encode(self, obs: np.ndarray) -> np.ndarray:
        """The builder's 0/1 float images in the configured dtype (uint8: 0/255)."""
        return (obs * 255).astype(np.uint8) if self._bytes else obs

    def _observations(self, robots: np.ndarray) -> dict[str, np.ndarray]:
        obs = self._encode(self._observer.build(self.world, robots))
        names = self.possible_agents
        return {names[i]: obs[k] for k, i in enumerate(robots)}

    def _infos(self, robots: np.ndarray, collision: np.ndarray) -> dict[str, dict[str, Any]]:
        world = self.world
        names = self.possible_agents
        positions = world.positions.tolist()
        goals = world.goals.tolist()
        headings = world.headings.tolist()
        steps = world.steps.tolist()
        optimal = world.goal_lb.tolist()
        reached = world.reached.tolist()
        kinds = collision.tolist()
        infos = {
            names[i]: {
                "cell": tuple(positions[i]),
                "goal": tuple(goals[i]),
                "heading": headings[i],
                "steps": steps[i],
                "optimal_length": optimal[i],
                "collided": kinds[i],
                "reached": reached[i],
            }
            for i in robots.tolist()
        }
        if self._lifelong:
            done = world.goals_reached.tolist()
            issued = world.goal_issued.tolist()
            for i in robots.tolist():
                info = infos[names[i]]
                info["goals_reached"] = done[i]
                info["goal_issued"] = issued[i]
        return infos

    def state(self) -> np.ndarray:
        if self.world is None:
            raise RuntimeError("state() called before reset(): call env.reset(seed=...) first")
        return build_state(self.world)

    # -- rendering ----------------------------------------------------------------------------
    def render(self) -> str | np.ndarray | None:
        if self.render_mode is None:
            return None
        if self.world is None:
            raise RuntimeError("render() called before reset(): call env.reset(seed=...) first")
        if self.render_mode == "ansi":
            return self._render_ansi()
        if self.render_mode == "human":
            print(self._render_ansi(), end="")
            return None
        return self._render_rgb()

    def _render_ansi(self) -> str:
        world = self.world
        chars = np.where(world.obstacles, "#", ".").astype("<U1")
        live = world.live
        waiting = ~world.reached | self._lifelong  # a lifelong robot always has a goal
        chars[world.goals[waiting, 0], world.goals[waiting, 1]] = "G"
        if len(world.moving_positions):
            chars[world.moving_positions[:, 0], world.moving_positions[:, 1]] = "o"
        for i in np.flatnonzero(world.on_grid):
            symbol = ROBOT_SYMBOLS[i] if i < len(ROBOT_SYMBOLS) else OVERFLOW_ROBOT_SYMBOL
            chars[world.positions[i, 0], world.positions[i, 1]] = symbol
        header = (
            f"step {world.t}/{self.config.max_steps}  live {int(live.sum())}/{world.num_robots}"
            f"  reached {int(world.reached.sum())}"
            + (f"  goals {int(world.goals_reached.sum())}" if self._lifelong else "")
        )
        rows = "\n".join("".join(row) for row in chars)
        return f"{header}\n{rows}\n{LEGEND}\n"

    def _render_rgb(self, cell_px: int = CELL_PX) -> np.ndarray:
        world = self.world
        on = np.flatnonzero(world.on_grid)
        waiting = np.flatnonzero(~world.reached | self._lifelong)  # lifelong: always a goal
        return paint_frame(
            world.obstacles,
            world.moving_positions,
            world.positions[on],
            on,
            world.goals[waiting],
            waiting,
            cell_px,
        )

    def close(self) -> None:
        self.world = None
