from __future__ import annotations

import pytest

import mrpp_bench
from mrpp_bench.core.config import ConfigError, EnvConfig

ROOM = """
....
.##.
....
"""


@pytest.mark.parametrize(
    ("env_id", "overrides", "match"),
    [
        ("mrpp/PaperStatic-v0", {"view_radius": 3}, r"view_radius=3 only applies to view='local'"),
        ("mrpp/Random-16x16-4r-v0", {"view": "global", "view_radius": 2}, "view_radius"),
        ("mrpp/PaperStatic-v0", {"map_path": "room.map"}, r"map_path .*map_kind='blocks'"),
        ("mrpp/Random-16x16-4r-v0", {"map_path": "room.map"}, r"map_kind='density'"),
        ("mrpp/PaperStatic-v0", {"map_text": ROOM}, r"map_text .*map_kind='ascii'"),
        ("mrpp/MovingAI-v0", {"map_path": "room.map", "map_text": ROOM}, "map_text"),
    ],
)
def test_an_override_that_does_not_apply_is_an_error(env_id, overrides, match):
    with pytest.raises(ConfigError, match=match):
        mrpp_bench.make(env_id, **overrides)


@pytest.mark.parametrize(
    ("field", "value", "applies", "does_not_apply", "match"),
    [
        ("density", 0.5, "mrpp/Random-16x16-4r-v0", "mrpp/PaperStatic-v0", "map_kind='blocks'"),
        ("density", 0.1, "mrpp/Moving-16x16-4r-v0", "mrpp/PaperOpen-v0", "map_kind='open'"),
        ("max_blocks", 10, "mrpp/PaperStatic-v0", "mrpp/Random-16x16-4r-v0", "map_kind='density'"),
        ("min_blocks", 2, "mrpp/PaperDynamic-v0", "mrpp/PaperOpen-v0", "map_kind='open'"),
        ("min_block_size", 2, "mrpp/PaperStatic-v0", "mrpp/Random-16x16-4r-v0", "'blocks'"),
        ("max_block_size", 2, "mrpp/PaperStatic-v0", "mrpp/PaperOpen-v0", "'blocks'"),
        (
            "moving_model",
            "random_walk",
            "mrpp/PaperDynamic-v0",
            "mrpp/PaperStatic-v0",
            "num_moving",
        ),
        ("moving_model", "random_walk", "mrpp/Moving-16x16-4r-v0", "mrpp/Random-16x16-4r-v0", "0"),
    ],
)
def test_a_field_is_accepted_where_it_applies_and_rejected_where_not(
    field, value, applies, does_not_apply, match
):
    assert getattr(mrpp_bench.make(applies, **{field: value}).unwrapped.config, field) == value
    with pytest.raises(ConfigError, match=rf"{field}=.*{match}.*drop {field}"):
        mrpp_bench.make(does_not_apply, **{field: value})


@pytest.mark.parametrize("field", ["height", "width"])
def test_fixed_maps_reject_a_size_and_report_their_own(field, movingai_files):
    map_path, _ = movingai_files
    with pytest.raises(ConfigError, match=rf"{field}=16 is not read with map_kind='movingai'"):
        mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(map_path), **{field: 16})
    ascii_map = {"map_kind": "ascii", "map_text": ROOM}
    with pytest.raises(ConfigError, match=rf"{field}=16 is not read with map_kind='ascii'"):
        mrpp_bench.make("mrpp/PaperStatic-v0", **ascii_map, **{field: 16})
    # The resolved config carries the map's real size (results metadata, config hash).
    config = mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(map_path)).unwrapped.config
    assert (config.height, config.width) == (6, 9)
    config = mrpp_bench.make("mrpp/PaperStatic-v0", **ascii_map).unwrapped.config
    assert (config.height, config.width) == (3, 4)


def test_view_radius_is_rejected_only_where_it_is_set_and_does_not_apply():
    assert mrpp_bench.make("mrpp/PaperStatic-v0").unwrapped.config.view == "global"
    assert mrpp_bench.make("mrpp/PaperStatic-v0", view_radius=5).unwrapped.config.view_radius == 5
    local = mrpp_bench.make("mrpp/PaperStatic-v0", view="local", view_radius=3)
    assert local.unwrapped.config.view_radius == 3
    # The family presets set view_radius=5 themselves; switching them to global view is fine.
    assert mrpp_bench.make("mrpp/Random-16x16-4r-v0", view="global").unwrapped.config.view == (
        "global"
    )
    with pytest.raises(ConfigError, match="view_radius=4"):
        mrpp_bench.make("mrpp/PaperStatic-v0", view="global", view_radius=4)


@pytest.mark.parametrize(
    ("env_id", "overrides", "match"),
    [
        # 10**5 robots took 14.5 s and 0.8 GB before failing at reset.
        ("mrpp/PaperStatic-v0", {"num_robots": 10**5}, r"num_robots=100000 needs 100001 free"),
        ("mrpp/PaperStatic-v0", {"num_robots": 10**9}, r"at most 1023 here"),
        ("mrpp/PaperStatic-v0", {"num_robots": 1024}, r"32x32 map has only 1024 free cells"),
        ("mrpp/Random-16x16-4r-v0", {"num_robots": 257}, r"needs 257 free cells"),
        ("mrpp/Random-16x16-4r-v0", {"num_moving": 253}, r"num_moving=253 needs 257 free"),
        ("mrpp/PaperDynamic-v0", {"num_moving": (1, 1020)}, r"lower num_robots or num_moving"),
        (
            "mrpp/PaperStatic-v0",
            {"map_kind": "ascii", "map_text": ROOM, "num_robots": 10},
            r"the 3x4 map 'ascii' has only 10 free cells",
        ),
    ],
)
def test_robots_and_obstacles_that_cannot_fit_fail_at_make(env_id, overrides, match):
    with pytest.raises(ConfigError, match=match):
        mrpp_bench.make(env_id, **overrides)


@pytest.mark.parametrize(
    "env_id",
    ["mrpp/Maze-31x31-32r-v0", "mrpp/Rooms-33x33-64r-v0", "mrpp/Warehouse-48x64-64r-v0"],
)
def test_a_generated_layout_names_its_own_free_cells_not_its_area(env_id):
    env = mrpp_bench.make(env_id)
    free = []
    for seed in range(3):  # the seed moves walls and doors, never the count
        env.reset(seed=seed)
        free.append(int((~env.world.obstacles).sum()))
    assert len(set(free)) == 1 and free[0] < env.map_height * env.map_width
    # A scenario that fits the area (961 cells of the maze) but not the free cells (598).
    too_many = free[0] + 1
    with pytest.raises(ConfigError, match=rf"has only {free[0]} free cells.*at most {free[0]} "):
        mrpp_bench.make(env_id, num_robots=too_many)


def test_a_scenario_that_just_fits_is_made_and_one_more_robot_is_not():
    env = mrpp_bench.make("mrpp/PaperOpen-v0", height=2, width=2, num_robots=3, max_steps=2)
    env.reset(seed=0)
    assert len(env.agents) == 3
    with pytest.raises(ConfigError, match=r"num_robots=4 needs 5 free cells .*at most 3 here"):
        mrpp_bench.make("mrpp/PaperOpen-v0", height=2, width=2, num_robots=4)


def test_config_json_and_hash_are_stable_and_tell_configs_apart():
    a = EnvConfig(num_moving=(1, 4))
    assert a.to_json() == EnvConfig(num_moving=[1, 4]).to_json()  # type: ignore[arg-type]
    assert a.config_hash() == EnvConfig().replace(num_moving=(1, 4)).config_hash()
    assert a.config_hash() != EnvConfig(num_moving=(1, 5)).config_hash()
    assert EnvConfig(density=0).config_hash() == EnvConfig(density=0.0).config_hash()
    assert len(a.config_hash()) == 12
    assert '"num_moving":[1,4]' in a.to_json()
