"""Presets: frozen dataclasses that name a config; looping over them registers the ids."""

from __future__ import annotations

from dataclasses import dataclass, field

from mrpp_bench.core.config import ConfigError, EnvConfig


@dataclass(frozen=True)
class Preset:
    """A registered environment id and the config it makes.

    Attributes:
        env_id: ``mrpp/Name-vN``.
        description: One line for ``mrpp-bench envs`` and the README table.
        config: The config ``make(env_id)`` builds (overrides replace fields of it).
    """

    env_id: str
    description: str
    config: EnvConfig = field(default_factory=EnvConfig)
    requires: tuple[str, ...] = ()
    fixed: tuple[tuple[str, object], ...] = ()

    def build(self, **overrides: object) -> EnvConfig:
        """The preset's config with ``overrides`` applied.

        Raises:
            ConfigError: if a field the preset requires (``requires``) is missing, or an
                override changes a field the preset fixes (``fixed``).
        """
        missing = [name for name in self.requires if overrides.get(name) is None]
        if missing:
            raise ConfigError(
                f"{self.env_id} needs {', '.join(f'{m}=...' for m in missing)}: {self.description}"
            )
        fixed = dict(self.fixed)
        if (
            fixed.get("map_kind") == "movingai"
            and overrides.get("scen_path") is not None
            and "num_robots" not in overrides
        ):
            # A .scen file says how many robots it holds: take its entries from the offset on.
            overrides = {**overrides, "num_robots": _scen_robots(overrides)}
        for name, value in overrides.items():
            if name in fixed and value != fixed[name]:
                raise ConfigError(
                    f"{self.env_id} fixes {name}={fixed[name]!r}; it cannot be overridden "
                    f"(got {name}={value!r}): drop it, or use an id whose {name} fits"
                )
        return self.config.replace(**{**fixed, **overrides})


def _scen_robots(overrides: dict[str, object]) -> int:
    """Robots a ``.scen`` file gives from ``scen_offset`` on (at least 1, so that a file that
    is missing or too short fails where it is read, with its own message)."""
    from mrpp_bench.core.maps import MapFormatError, load_movingai_scen

    path = str(overrides["scen_path"])
    offset = overrides.get("scen_offset", 0)
    try:
        entries = len(load_movingai_scen(path))
    except (OSError, MapFormatError):
        return 1
    return max(entries - offset, 1) if isinstance(offset, int) else 1


#: The study's setting: 32x32, four robots, shared upper-right goal, relative actions, global view.
PAPER_BASE = EnvConfig(
    height=32,
    width=32,
    map_kind="blocks",
    min_blocks=0,
    max_blocks=50,
    min_block_size=1,
    max_block_size=3,
    num_robots=4,
    goal_mode="upper_right",
    action_set="relative",
    view="global",
    reward="paper_astar",
    on_goal="remove",
    max_steps=256,
)

PAPER_PRESETS = (
    Preset(
        "mrpp/PaperStatic-v0",
        "Bae et al. 2019 static: 32x32, 4 robots, shared upper-right goal, 0-50 blocks",
        PAPER_BASE,
    ),
    Preset(
        "mrpp/PaperDynamic-v0",
        "Bae et al. 2019 dynamic: 0-25 blocks and 1-4 bouncing moving obstacles",
        PAPER_BASE.replace(max_blocks=25, num_moving=(1, 4), moving_model="bounce"),
    ),
    Preset(
        "mrpp/PaperOpen-v0",
        "Bae et al. 2019 open map: no obstacles, 4 robots, shared upper-right goal",
        PAPER_BASE.replace(map_kind="open"),
    ),
)

FAMILY_SIZES = (16, 32, 64)
FAMILY_ROBOTS = (4, 16, 64)


def _family_base(size: int, robots: int) -> EnvConfig:
    return _hard_base(
        (size, size),
        64 if size <= 32 else 128,
        map_kind="density",
        density=0.2,
        num_robots=robots,
    )


def _fits(size: int, robots: int) -> bool:
    # Keep at most one robot per 8 cells so that starts and goals are not a packed crowd.
    return robots * 8 <= size * size


def family_presets() -> tuple[Preset, ...]:
    """``mrpp/Random-{S}x{S}-{N}r-v0`` and ``mrpp/Moving-{S}x{S}-{N}r-v0`` where they fit."""
    presets = []
    for size in FAMILY_SIZES:
        for robots in FAMILY_ROBOTS:
            if not _fits(size, robots):
                continue
            base = _family_base(size, robots)
            presets.append(
                Preset(
                    f"mrpp/Random-{size}x{size}-{robots}r-v0",
                    f"{size}x{size} density 0.2, {robots} robots, random goals, local view r=5",
                    base,
                )
            )
            presets.append(
                Preset(
                    f"mrpp/Moving-{size}x{size}-{robots}r-v0",
                    f"as Random-{size}x{size}-{robots}r plus {size // 8} random-walk obstacles",
                    base.replace(num_moving=size // 8, moving_model="random_walk"),
                )
            )
    return tuple(presets)


@dataclass(frozen=True)
class HardFamily:
    """A hard map family: its generator config and the robot counts registered for it.

    Attributes:
        name: The id prefix (``Maze``, ``Warehouse``, ``Rooms``, ``Dense``).
        what: The map, for the descriptions.
        config: The family's config at one robot count (``num_robots`` is replaced).
        robots: The registered robot counts (the largest is about 25% of the free cells).
    """

    name: str
    what: str
    config: EnvConfig
    robots: tuple[int, ...]


def _hard_base(size: tuple[int, int], max_steps: int, **map_fields: object) -> EnvConfig:
    """The general and hard families' rules (random goals, absolute actions, local view
    radius 5, sparse reward, robots leave on arrival) on a generated map."""
    height, width = size
    return EnvConfig(
        height=height,
        width=width,
        goal_mode="random",
        action_set="absolute",
        view="local",
        view_radius=5,
        reward="sparse",
        on_goal="remove",
        max_steps=max_steps,
        **map_fields,
    )


#: The warehouse and rooms generators' settings, shared by the hard and lifelong families.
WAREHOUSE_MAP: dict[str, object] = {
    "map_kind": "warehouse",
    "shelf_length": 8,
    "shelf_depth": 2,
    "aisle_width": 1,
    "band_width": 6,
}
ROOMS_MAP: dict[str, object] = {"map_kind": "rooms", "room_size": 7, "door_width": 1}

#: The hard families (mrpp-bench 0.4). Sizes and counts are chosen so that the reference
#: results separate the methods (``experiments/results/reference``).
HARD_FAMILIES = (
    HardFamily(
        "Maze",
        "perfect maze, corridors 2 wide (598 free cells)",
        _hard_base((31, 31), 512, map_kind="maze", corridor_width=2, wall_width=1),
        (32, 64, 128),
    ),
    HardFamily(
        "Rooms",
        "4x4 rooms of 7x7, one door 1 wide in each shared wall (808 free cells)",
        _hard_base((33, 33), 256, **ROOMS_MAP),
        (64, 128, 192),
    ),
    HardFamily(
        "Warehouse",
        "15x5 shelf blocks of 2x8, aisles 1 wide, robots start and end in 6-wide side bands",
        _hard_base((48, 64), 256, **WAREHOUSE_MAP),
        (64, 128, 256),
    ),
    HardFamily(
        "Dense",
        "density 0.3, largest free component only (~650 free cells)",
        _hard_base((32, 32), 256, map_kind="density", density=0.3, single_component=True),
        (32, 96, 160),
    ),
)

#: The variants of every hard family: id infix, version, what it adds, the fields it changes.
HARD_VARIANTS: tuple[tuple[str, int, str, dict[str, object]], ...] = (
    ("", 0, "robots leave on arrival", {}),
    ("Moving", 0, "robots leave on arrival, plus random-walk moving obstacles", {}),
    (
        "MAPF",
        1,
        "classical MAPF: robots stay live on their goals and may leave them; solved when all "
        "stand on their goals at once",
        {"on_goal": "nothing"},
    ),
    (
        "MAPF",
        0,
        "parking (stricter than classical MAPF, kept for the results made with it): a robot's "
        "first arrival is final",
        {"on_goal": "stay"},
    ),
)


def hard_presets() -> tuple[Preset, ...]:
    """``mrpp/{Family}{Variant}-{H}x{W}-{N}r-v{K}`` for every hard family, variant and count
    (the MAPF variant twice: ``-v1`` classical, ``-v0`` parking)."""
    presets = []
    for family in HARD_FAMILIES:
        base = family.config
        size = f"{base.height}x{base.width}"
        for infix, version, what, fields in HARD_VARIANTS:
            for robots in family.robots:
                changes: dict[str, object] = {"num_robots": robots, **fields}
                if infix == "Moving":
                    changes |= {"num_moving": base.width // 8, "moving_model": "random_walk"}
                    what = f"robots leave on arrival, plus {base.width // 8} random-walk obstacles"
                presets.append(
                    Preset(
                        f"mrpp/{family.name}{infix}-{size}-{robots}r-v{version}",
                        f"{size} {family.what}, {robots} robots; {what}",
                        base.replace(**changes),
                    )
                )
    return tuple(presets)


#: The lifelong families (mrpp-bench 0.5, ``on_goal="next"``): a robot on its goal gets its
#: next one at once, the episode runs ``max_steps`` steps and throughput is what counts.
LIFELONG_FAMILIES = (
    HardFamily(
        "Warehouse",
        "21x5 shelf blocks of 2x8, aisles 1 wide (2416 free cells); goals in the 6-wide side "
        "bands (stations)",
        _hard_base((64, 64), 256, **WAREHOUSE_MAP),
        (32, 128, 256),
    ),
    HardFamily(
        "Random",
        "density 0.2, largest free component only (no pocket where a robot scores at will)",
        _hard_base((32, 32), 256, map_kind="density", density=0.2, single_component=True),
        (16, 64, 128),
    ),
    HardFamily(
        "Rooms",
        "4x4 rooms of 7x7, one door 1 wide in each shared wall (808 free cells)",
        _hard_base((33, 33), 256, **ROOMS_MAP),
        (16, 64, 128),
    ),
)


def lifelong_presets() -> tuple[Preset, ...]:
    """``mrpp/Lifelong{Family}[Moving]-{H}x{W}-{N}r-v0`` for every lifelong family and count."""
    presets = []
    for family in LIFELONG_FAMILIES:
        base = family.config.replace(on_goal="next")
        size = f"{base.height}x{base.width}"
        moving = base.width // 8
        for infix, changes, what in (
            ("", {}, "no moving obstacles"),
            (
                "Moving",
                {"num_moving": moving, "moving_model": "random_walk"},
                f"plus {moving} random-walk moving obstacles",
            ),
        ):
            for robots in family.robots:
                presets.append(
                    Preset(
                        f"mrpp/Lifelong{family.name}{infix}-{size}-{robots}r-v0",
                        f"lifelong {size} {family.what}, {robots} robots, {base.max_steps} "
                        f"steps; {what}",
                        base.replace(num_robots=robots, **changes),
                        # A lifelong id stays lifelong (another on_goal is another id's task).
                        fixed=(("on_goal", "next"),),
                    )
                )
    return tuple(presets)


MOVINGAI_PRESET = Preset(
    "mrpp/MovingAI-v0",
    "a MovingAI .map file (map_path=, optional scen_path=), 4 robots, random goals, local view",
    # Validated as an open map until make() adds the map file.
    _family_base(32, 4).replace(map_kind="open", max_steps=256),
    requires=("map_path",),
    fixed=(("map_kind", "movingai"),),
)
#: MovingAI maps under classical MAPF: a ``.scen``'s first N entries as the field plays them.
MOVINGAI_CLASSICAL_PRESET = Preset(
    "mrpp/MovingAI-v1",
    "a MovingAI .map file (map_path=, optional scen_path=) under classical MAPF: robots stay "
    "live on their goals; solved when all stand on them at once",
    _family_base(32, 4).replace(map_kind="open", max_steps=256, on_goal="nothing"),
    requires=("map_path",),
    fixed=(("map_kind", "movingai"),),
)

#: The documentation's env families: page slug, title, and what the family is for.
FAMILY_PAGES: dict[str, tuple[str, str]] = {
    "paper": (
        "The study (Paper)",
        "The 2019 study's setting (Bae et al.): a 32x32 map of random blocks, four robots heading "
        "for one shared goal in the upper-right corner, relative actions, a global view and the "
        "study's shaped reward. `PaperDynamic` adds bouncing moving obstacles, `PaperOpen` has "
        "no obstacles.",
    ),
    "random": (
        "Random and Moving",
        "The general families: random maps of cell density 0.2, each robot with its own random "
        "goal, absolute actions, an 11x11 local view and a sparse reward. `Moving` adds "
        "random-walk moving obstacles (one per 8 columns).",
    ),
    "maze": ("Maze", "Hard: a seeded perfect maze with corridors 2 wide, up to 128 robots."),
    "rooms": ("Rooms", "Hard: 4x4 rooms of 7x7 joined by doors 1 wide, up to 192 robots."),
    "warehouse": (
        "Warehouse",
        "Hard: shelf blocks with aisles 1 wide; robots start and end in free bands at the left "
        "and right, up to 256 robots.",
    ),
    "dense": (
        "Dense",
        "Hard: random maps of density 0.3 with only the largest free component kept.",
    ),
    "lifelong-warehouse": (
        "Lifelong Warehouse",
        'Lifelong (`on_goal="next"`): robots shuttle between stations in the side bands of a '
        "64x64 warehouse; a robot on its goal gets its next one at once.",
    ),
    "lifelong-random": (
        "Lifelong Random",
        "Lifelong on random 32x32 maps of density 0.2 (largest free component only).",
    ),
    "lifelong-rooms": ("Lifelong Rooms", "Lifelong on the Rooms map (4x4 rooms of 7x7)."),
    "movingai": (
        "MovingAI maps",
        "Any map of the MovingAI benchmark (`.map`), with its scenarios (`.scen`) for starts "
        "and goals where given.",
    ),
}


def family_of(env_id: str) -> str:
    """The documentation family (a key of ``FAMILY_PAGES``) of a registered id.

    Raises:
        ValueError: for an id of no family (a new preset must be given one).
    """
    name = env_id.removeprefix("mrpp/").split("-")[0]
    if name.startswith("Paper"):
        return "paper"
    if name == "MovingAI":
        return "movingai"
    if name in ("Random", "Moving"):
        return "random"
    base = name.removesuffix("Moving").removesuffix("MAPF")
    slug = (
        f"lifelong-{base.removeprefix('Lifelong').lower()}"
        if base.startswith("Lifelong")
        else base.lower()
    )
    if slug not in FAMILY_PAGES:
        raise ValueError(f"{env_id} belongs to no family of FAMILY_PAGES: add one for it")
    return slug


ALL_PRESETS: tuple[Preset, ...] = (
    *PAPER_PRESETS,
    *family_presets(),
    *hard_presets(),
    *lifelong_presets(),
    MOVINGAI_PRESET,
    MOVINGAI_CLASSICAL_PRESET,
)
