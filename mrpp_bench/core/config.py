"""The one configuration of a multi-robot world and its environment: a frozen dataclass.

Every field is overridable through ``mrpp_bench.make(env_id, **overrides)``. Values are checked
when the config is built, so a bad value fails at ``make`` and not in the middle of an episode.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from typing import Any, Literal

MapKind = Literal["blocks", "density", "open", "maze", "warehouse", "rooms", "ascii", "movingai"]
GoalMode = Literal["upper_right", "random"]
MovingModel = Literal["bounce", "random_walk"]
ActionSet = Literal["absolute", "relative"]
View = Literal["global", "local"]
RewardKind = Literal["paper", "paper_astar", "sparse"]
OnGoal = Literal["remove", "stay", "next", "nothing"]
CollisionMode = Literal["continue", "terminate"]
ObservationDtype = Literal["float32", "uint8"]
Guidance = Literal["none", "cost_to_go"]

_CHOICES: dict[str, tuple[str, ...]] = {
    "map_kind": ("blocks", "density", "open", "maze", "warehouse", "rooms", "ascii", "movingai"),
    "goal_mode": ("upper_right", "random"),
    "moving_model": ("bounce", "random_walk"),
    "action_set": ("absolute", "relative"),
    "view": ("global", "local"),
    "reward": ("paper", "paper_astar", "sparse"),
    "on_goal": ("remove", "stay", "next", "nothing"),
    "collision": ("continue", "terminate"),
    "observation_dtype": ("float32", "uint8"),
    "guidance": ("none", "cost_to_go"),
}


class ConfigError(ValueError):
    """A configuration value is invalid or the configuration cannot be satisfied."""


def _not_applicable(config: EnvConfig, name: str) -> str | None:
    """Why an explicitly set field ``name`` has no effect on ``config``, or None if it has."""
    if name == "map_path" and config.map_kind != "movingai":
        return (
            f"map_path is only read with map_kind='movingai', but map_kind={config.map_kind!r}: "
            "use mrpp/MovingAI-v0 (or map_kind='movingai'), or drop map_path"
        )
    if name == "map_text" and config.map_kind != "ascii":
        return (
            f"map_text is only read with map_kind='ascii', but map_kind={config.map_kind!r}: "
            "add map_kind='ascii', or drop map_text"
        )
    if name == "scen_offset" and config.scen_path is None:
        return (
            f"scen_offset={config.scen_offset!r} picks .scen entries, but there is no "
            "scen_path: add scen_path=FILE.scen (with mrpp/MovingAI-v0), or drop scen_offset"
        )
    if name == "view_radius" and config.view != "local":
        return (
            f"view_radius={config.view_radius} only applies to view='local', but "
            f"view={config.view!r}: add view='local', or drop view_radius"
        )
    if name == "density" and config.map_kind != "density":
        return (
            f"density={config.density!r} is only read with map_kind='density', but "
            f"map_kind={config.map_kind!r}: add map_kind='density' (the mrpp/Random and Moving "
            "ids have it), or drop density"
        )
    for kind, fields in _GENERATOR_FIELDS.items():
        if name in fields and config.map_kind != kind:
            return (
                f"{name}={getattr(config, name)!r} is only read with map_kind={kind!r}, but "
                f"map_kind={config.map_kind!r}: add map_kind={kind!r}, or drop {name}"
            )
    if name in _BLOCK_FIELDS and config.map_kind != "blocks":
        return (
            f"{name}={getattr(config, name)!r} is only read with map_kind='blocks', but "
            f"map_kind={config.map_kind!r}: add map_kind='blocks' (PaperStatic and PaperDynamic "
            f"have it), or drop {name}"
        )
    if name == "moving_model" and config.moving_range[1] == 0:
        return (
            f"moving_model={config.moving_model!r} has no effect without moving obstacles "
            f"(num_moving={config.num_moving!r}): add num_moving=N (the mrpp/Moving ids have it), "
            "or drop moving_model"
        )
    if name in ("height", "width") and config.map_kind in ("ascii", "movingai"):
        source = "map_text" if config.map_kind == "ascii" else "map_path's file"
        return (
            f"{name}={getattr(config, name)!r} is not read with map_kind={config.map_kind!r}: "
            f"the map's size comes from {source}; drop {name}"
        )
    return None


#: The fields only ``map_kind="blocks"`` reads.
_BLOCK_FIELDS = ("min_blocks", "max_blocks", "min_block_size", "max_block_size")
#: The fields only one generator reads (mrpp-bench 0.4), by map kind.
_GENERATOR_FIELDS = {
    "density": ("single_component",),
    "maze": ("corridor_width", "wall_width"),
    "rooms": ("room_size", "door_width"),
    "warehouse": ("shelf_length", "shelf_depth", "aisle_width", "band_width"),
}
#: Fields added after configs were first hashed: left out of ``to_json`` while at their
#: default, so the configs (and results) of earlier versions keep their hashes.
_LATER_FIELDS = (
    *(name for fields in _GENERATOR_FIELDS.values() for name in fields),
    "scen_offset",
    "observation_dtype",
    "guidance",
)


#: Config fields that change the observations but not the episodes (same maps, starts, goals and
#: rules): reports let an env with only these overridden stand for its id, and a checkpoint
#: trained with them plays on another id once they are set there.
OBSERVATION_ONLY = frozenset({"guidance", "observation_dtype"})


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an episode distribution and the rules.

    Attributes:
        height: Map rows. ``ascii`` and ``movingai`` maps have their own size: setting it there
            is an error, and the env's resolved config (``env.config``) carries the map's size.
        width: Map columns (same).
        map_kind: ``blocks`` (random rectangles), ``density`` (each cell blocked with probability
            ``density``), ``open``, ``maze`` (a perfect maze), ``warehouse`` (shelf blocks and
            aisles, free side bands), ``rooms`` (a grid of rooms joined by doors), ``ascii``
            (``map_text``) or ``movingai`` (``map_path``).
        min_blocks: Fewest rectangular blocks for ``blocks`` maps.
        max_blocks: Most blocks (count uniform in ``[min_blocks, max_blocks]``).
        min_block_size: Smallest block side in cells.
        max_block_size: Largest block side in cells.
        density: Obstacle probability per cell for ``density`` maps.
        single_component: ``density`` maps only: block every free cell outside the largest
            connected free component (the hard ``Dense`` ids), so starts and goals all lie in
            one component.
        corridor_width: ``maze`` corridor width in cells.
        wall_width: ``maze`` wall thickness in cells.
        room_size: ``rooms`` room side in cells (walls are one cell thick).
        door_width: ``rooms`` door width in cells (one door in every shared wall).
        shelf_length: ``warehouse`` shelf block length (columns).
        shelf_depth: ``warehouse`` shelf block depth (rows).
        aisle_width: ``warehouse`` aisle width between and around shelf blocks.
        band_width: ``warehouse`` width of the free bands at the left and right sides, where
            robots start and where their goals lie.
        map_text: ASCII map for ``map_kind="ascii"`` (`.` free, `#`/`@` blocked).
        map_path: MovingAI ``.map`` file for ``map_kind="movingai"``.
        scen_path: Optional MovingAI ``.scen`` file; its entries ``scen_offset ..
            scen_offset + num_robots - 1`` give the starts and goals instead of random ones
            (``mrpp/MovingAI-v0`` with ``scen_path`` and no ``num_robots`` takes every entry
            from the offset on). The same entries every reset: only moving obstacles differ.
        scen_offset: The first ``.scen`` entry used (0-based), to play other entries.
        num_robots: Number of robots ``robot_0 .. robot_{n-1}``.
        goal_mode: ``upper_right`` (every robot's goal is ``(0, W-1)``, the study) or ``random``
            (distinct random goals, each reachable from its robot's start).
        num_moving: Moving obstacles: an int, or ``(low, high)`` for a uniform count per episode.
        moving_model: ``bounce`` (straight on, reverse when blocked) or ``random_walk``.
        action_set: ``absolute`` (0 stay, 1 up, 2 down, 3 left, 4 right) or ``relative``
            (0 forward, 1 turn left and move, 2 turn right and move, 3 turn back and move, 4 wait).
        view: ``global`` (whole map) or ``local`` (robot-centred crop of ``view_radius``).
        view_radius: Radius ``r`` of the local crop, which is ``2r+1`` cells wide.
        reward: ``paper``, ``paper_astar`` or ``sparse`` (see ``docs/rules.md``).
        on_goal: ``remove`` takes an arrived robot off the grid, ``stay`` leaves it as an obstacle
            for good (its first arrival is final: stricter than classical MAPF), ``next``
            (lifelong) gives it its next goal at once (each robot's goals come from its own
            stream seeded by the reset seed; the episode ends at ``max_steps``), ``nothing``
            (classical MAPF, POGEMA's ``on_target="nothing"``) leaves it live on its goal, free
            to step off and come back; the episode ends for every robot at the first step after
            which all stand on their goals (solved), else at ``max_steps``.
        collision: ``continue`` (a collided robot stays in place and goes on) or ``terminate``
            (its episode ends as a failure; it stays on the grid as an obstacle).
        max_steps: Steps after which all live robots are truncated.
        max_retries: Map and scenario draws tried before giving up with ``ConfigError``.
        observation_dtype: ``"float32"`` (default): observations are 0/1 floats in
            ``Box(0, 1)``; ``"uint8"``: the same images as bytes, 0/255 in ``Box(0, 255,
            uint8)``, for libraries that expect images (stable-baselines3's ``CnnPolicy``
            divides by 255). Only the encoding changes, never the episode.
        guidance: ``"none"`` (default) or ``"cost_to_go"``: four more 0/1 observation channels
            after the others (the heuristic channels of DHC, Ma et al. 2021): channel ``d``
            (up, down, left, right) is 1 on every free cell of the view from which one step in
            direction ``d`` brings the robot one step closer to its own goal on the static map
            (breadth-first distance). What a local view cannot show of the way to a goal beyond
            its crop, and what a small network finds hard to compute from a global one. Only
            the observation changes, never the episode.
    """

    height: int = 32
    width: int = 32
    map_kind: MapKind = "blocks"
    min_blocks: int = 0
    max_blocks: int = 50
    min_block_size: int = 1
    max_block_size: int = 3
    density: float = 0.2
    single_component: bool = False
    corridor_width: int = 1
    wall_width: int = 1
    room_size: int = 7
    door_width: int = 1
    shelf_length: int = 8
    shelf_depth: int = 2
    aisle_width: int = 1
    band_width: int = 4
    map_text: str | None = None
    map_path: str | None = None
    scen_path: str | None = None
    scen_offset: int = 0
    num_robots: int = 4
    goal_mode: GoalMode = "upper_right"
    num_moving: int | tuple[int, int] = 0
    moving_model: MovingModel = "bounce"
    action_set: ActionSet = "relative"
    view: View = "global"
    view_radius: int = 5
    reward: RewardKind = "paper_astar"
    on_goal: OnGoal = "remove"
    collision: CollisionMode = "continue"
    max_steps: int = 256
    max_retries: int = 100
    observation_dtype: ObservationDtype = "float32"
    guidance: Guidance = "none"

    def __post_init__(self) -> None:
        for name, choices in _CHOICES.items():
            value = getattr(self, name)
            if value not in choices:
                raise ConfigError(f"{name}={value!r} is not valid; choose one of {choices}")
        for name in ("height", "width", "num_robots", "max_steps", "max_retries"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
        for name in (
            "corridor_width",
            "wall_width",
            "room_size",
            "door_width",
            "shelf_length",
            "shelf_depth",
            "aisle_width",
            "band_width",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
        if (
            not isinstance(self.scen_offset, int)
            or isinstance(self.scen_offset, bool)
            or self.scen_offset < 0
        ):
            raise ConfigError(f"scen_offset must be an integer >= 0, got {self.scen_offset!r}")
        if not isinstance(self.single_component, bool):
            raise ConfigError(
                f"single_component must be True or False, got {self.single_component!r}"
            )
        if self.door_width > self.room_size:
            raise ConfigError(
                f"door_width={self.door_width} is wider than room_size={self.room_size}: "
                "a door fits in one wall of a room"
            )
        if not isinstance(self.view_radius, int) or self.view_radius < 1:
            raise ConfigError(f"view_radius must be an integer >= 1, got {self.view_radius!r}")
        if not 0.0 <= float(self.density) < 1.0:
            raise ConfigError(f"density must be in [0, 1), got {self.density!r}")
        if not 0 <= self.min_blocks <= self.max_blocks:
            raise ConfigError(
                f"need 0 <= min_blocks <= max_blocks, got {self.min_blocks}, {self.max_blocks}"
            )
        if not 1 <= self.min_block_size <= self.max_block_size:
            raise ConfigError(
                "need 1 <= min_block_size <= max_block_size, got "
                f"{self.min_block_size}, {self.max_block_size}"
            )
        low, high = self.moving_range
        if not 0 <= low <= high:
            raise ConfigError(
                f"num_moving must be an int >= 0 or a (low, high) pair, got {self.num_moving!r}"
            )
        if self.map_kind == "ascii" and not self.map_text:
            raise ConfigError("map_kind='ascii' needs map_text (rows of '.', '#' or '@')")
        if self.map_kind == "movingai" and not self.map_path:
            raise ConfigError(
                "map_kind='movingai' needs map_path= pointing to a MovingAI .map file"
            )
        if self.scen_path is not None and self.map_kind != "movingai":
            raise ConfigError("scen_path is only read with map_kind='movingai' (and map_path)")
        if self.on_goal == "next" and self.goal_mode != "random" and self.scen_path is None:
            raise ConfigError(
                "on_goal='next' draws each robot's goals at random; it needs "
                f"goal_mode='random', got goal_mode={self.goal_mode!r}"
            )
        if (
            self.goal_mode == "upper_right"
            and self.on_goal in ("stay", "nothing")
            and self.num_robots > 1
        ):
            raise ConfigError(
                f"a shared goal with on_goal={self.on_goal!r} lets only one robot stand on it: "
                "use on_goal='remove' or goal_mode='random'"
            )

    @property
    def moving_range(self) -> tuple[int, int]:
        """``num_moving`` as a ``(low, high)`` pair."""
        value = self.num_moving
        if isinstance(value, int) and not isinstance(value, bool):
            return (value, value)
        if isinstance(value, tuple | list) and len(value) == 2:
            return (int(value[0]), int(value[1]))
        raise ConfigError(f"num_moving must be an int or a (low, high) pair, got {value!r}")

    @property
    def cells_needed(self) -> int:
        """The fewest free cells a scenario of this config needs.

        Distinct starts, the goals as the goal mode places them (one shared cell for
        ``upper_right``, else each robot's goal apart from its own start; a ``.scen`` brings
        its own), and the largest number of moving obstacles, which start apart from both.
        """
        n = self.num_robots
        if self.scen_path is not None:
            robots = n
        elif self.goal_mode == "upper_right":
            robots = n + 1
        else:
            robots = max(n, 2)
        return robots + self.moving_range[1]

    def check_capacity(self, free_cells: int, where: str) -> None:
        """Raise ``ConfigError`` if the scenario cannot fit into ``free_cells`` cells.

        Args:
            free_cells: Free cells of the map (for a generated map, at most ``height * width``).
            where: The map, for the message (e.g. ``"a 32x32 map"``).

        Raises:
            ConfigError: naming ``num_robots`` (and ``num_moving``) and the limit.
        """
        needed = self.cells_needed
        if needed <= free_cells:
            return
        moving = self.moving_range[1]
        if self.scen_path is not None:
            parts = f"{self.num_robots} starts"
        elif self.goal_mode == "upper_right":
            parts = f"{self.num_robots} starts and the shared goal"
        else:
            parts = f"{self.num_robots} starts and their goals"
        if moving:
            parts += f" and {moving} moving obstacles"
        limit = max(free_cells - (needed - self.num_robots), 0)
        fields = "num_robots or num_moving" if moving else "num_robots"
        raise ConfigError(
            f"num_robots={self.num_robots}"
            + (f" with num_moving={self.num_moving!r}" if moving else "")
            + f" needs {needed} free cells ({parts}), but {where} has only {free_cells} free "
            f"cells: lower {fields} (at most {limit} here) or use a larger map"
        )

    def to_json(self) -> str:
        """The resolved config as JSON (``dataclasses.asdict``, sorted keys, compact)."""
        fields = dataclasses.asdict(self)
        fields["density"] = float(self.density)
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for name in _LATER_FIELDS:
            if fields[name] == defaults[name]:
                del fields[name]
        if not isinstance(self.num_moving, int):
            fields["num_moving"] = list(self.moving_range)
        return json.dumps(fields, sort_keys=True, separators=(",", ":"))

    def config_hash(self) -> str:
        """A short stable hash of ``to_json()``: equal configs, equal hashes."""
        # Kept on the (frozen) instance: every episode's rows carry it.
        found = self.__dict__.get("_config_hash")
        if found is None:
            found = hashlib.sha256(self.to_json().encode()).hexdigest()[:12]
            object.__setattr__(self, "_config_hash", found)
        return found

    @property
    def num_channels(self) -> int:
        """Observation channels: 5, plus the cell ahead with relative actions, plus 4 with
        ``guidance="cost_to_go"``."""
        return (6 if self.action_set == "relative" else 5) + (4 if self.guidance != "none" else 0)

    def replace(self, **overrides: Any) -> EnvConfig:
        """A copy with some fields changed.

        Raises:
            ConfigError: for an unknown field name, and for a field set to a value other than
                its default that the resulting config does not read (``map_path`` without
                ``map_kind='movingai'``, ``map_text`` without ``map_kind='ascii'``,
                ``view_radius`` with ``view='global'``, ``density`` without
                ``map_kind='density'``, ``min_blocks``/``max_blocks``/``min_block_size``/
                ``max_block_size`` without ``map_kind='blocks'``, ``moving_model`` without
                moving obstacles, ``height``/``width`` on an ``ascii`` or ``movingai`` map).
        """
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ConfigError(
                f"unknown config field(s) {unknown}; valid fields are {sorted(names)}"
            )
        if isinstance(overrides.get("num_moving"), list):
            overrides["num_moving"] = tuple(overrides["num_moving"])
        config = dataclasses.replace(self, **overrides)
        # A field given explicitly, with a value other than its default, must take effect.
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for name in sorted(overrides):
            if overrides[name] != defaults[name]:
                why = _not_applicable(config, name)
                if why is not None:
                    raise ConfigError(why)
        return config
