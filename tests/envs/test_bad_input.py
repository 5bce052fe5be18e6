"""Bad input raises an exception that says what is wrong; nothing crashes later."""

from __future__ import annotations

import numpy as np
import pytest

import mrpp_bench
from mrpp_bench.core.config import ConfigError


@pytest.fixture
def env():
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    env.reset(seed=0)
    return env


def all_wait(env):
    return {a: 4 for a in env.agents}


@pytest.mark.parametrize("bad", [5, -1, 99])
def test_action_out_of_range(env, bad):
    actions = all_wait(env) | {"robot_1": bad}
    with pytest.raises(ValueError, match=r"robot_1.*Discrete\(5\)"):
        env.step(actions)
    # The failed step changed nothing: a good step still works from t=0.
    env.step(all_wait(env))
    assert env.world.t == 1


@pytest.mark.parametrize("bad", [1.0, "1", None, True, np.array([1, 2]), np.float32(2)])
def test_action_of_wrong_type(env, bad):
    with pytest.raises(TypeError, match="robot_0 must be an integer"):
        env.step(all_wait(env) | {"robot_0": bad})


@pytest.mark.parametrize("good", [np.int64(1), np.array(2), np.array([3], dtype=np.int32)])
def test_numpy_integer_actions_are_accepted(env, good):
    env.step(all_wait(env) | {"robot_0": good})
    assert env.world.t == 1


def test_unknown_agent(env):
    with pytest.raises(KeyError, match="robot_7"):
        env.step(all_wait(env) | {"robot_7": 0})


def test_missing_action(env):
    actions = all_wait(env)
    del actions["robot_2"]
    with pytest.raises(ValueError, match="robot_2"):
        env.step(actions)


def test_step_before_reset():
    env = mrpp_bench.make("mrpp/PaperStatic-v0")
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"robot_0": 0})
    with pytest.raises(RuntimeError, match="reset"):
        env.state()


def test_step_after_the_episode_ended():
    # Empty dicts, as PettingZoo's wrappers give (tests/envs/test_supersuit.py has more).
    env = mrpp_bench.make("mrpp/PaperStatic-v0", max_steps=1)
    env.reset(seed=0)
    env.step(all_wait(env))
    assert env.step({"robot_0": 4}) == ({}, {}, {}, {}, {})


def test_actions_for_done_robots_are_ignored():
    env = mrpp_bench.make("mrpp/PaperOpen-v0", on_goal="remove")
    env.reset(seed=0)
    # Force robot_0 next to the shared goal so that it arrives in one step.
    world = env.world
    target = np.array([0, 30])
    assert world.robot_grid[0, 30] < 0, "seed 0 must leave (0, 30) free for this case"
    world.robot_grid[tuple(world.positions[0])] = -1
    world.positions[0] = target
    world.robot_grid[0, 30] = 0
    world.headings[0] = 3  # right
    _, _, terms, _, _ = env.step(all_wait(env) | {"robot_0": 0})
    assert terms["robot_0"] and "robot_0" not in env.agents
    # TorchRL's wrapper keeps sending actions for finished robots, even invalid ones.
    env.step(all_wait(env) | {"robot_0": 0})
    env.step(all_wait(env) | {"robot_0": 17})
    assert env.world.t == 3


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"num_robots": 2000}, "free cells"),
        ({"view": "panorama"}, "view='panorama' is not valid"),
        ({"num_robots": 0}, "num_robots must be a positive integer"),
        ({"density": 1.5}, "density"),
        ({"no_such_field": 1}, "unknown config field"),
        ({"on_goal": "stay"}, "shared goal"),
        ({"num_moving": (3, 1)}, "num_moving"),
    ],
)
def test_impossible_or_invalid_config(overrides, match):
    with pytest.raises(ConfigError, match=match):
        env = mrpp_bench.make("mrpp/PaperStatic-v0", **overrides)
        env.reset(seed=0)


def test_walled_in_goal_on_a_fixed_map():
    text = """
    ......#.
    ......##
    ........
    """
    env = mrpp_bench.make("mrpp/PaperStatic-v0", map_kind="ascii", map_text=text)
    with pytest.raises(ConfigError, match=r"goal \(0, 7\)"):
        env.reset(seed=0)


def test_movingai_without_a_map_path():
    with pytest.raises(ConfigError, match="map_path"):
        mrpp_bench.make("mrpp/MovingAI-v0")


def test_bad_render_mode():
    with pytest.raises(ValueError, match="render_mode"):
        mrpp_bench.make("mrpp/PaperStatic-v0", render_mode="rgb")


def test_a_field_the_preset_fixes_cannot_be_overridden(tmp_path):
    path = tmp_path / "m.map"
    path.write_text("type octile\nheight 3\nwidth 4\nmap\n....\n....\n....\n")
    with pytest.raises(ConfigError, match="fixes map_kind='movingai'"):
        mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(path), map_kind="blocks")
    # Repeating the fixed value is harmless.
    env = mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(path), map_kind="movingai")
    assert env.map_height == 3 and env.map_width == 4


def test_a_missing_or_folder_map_path_is_named(tmp_path, movingai_files):
    missing = tmp_path / "nope.map"
    with pytest.raises(ConfigError, match=rf"map_path {missing} does not exist"):
        mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(missing))
    with pytest.raises(ConfigError, match=rf"map_path {tmp_path} is a folder, give a .map file"):
        mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(tmp_path))
    map_path, _ = movingai_files
    with pytest.raises(ConfigError, match=rf"scen_path {missing} does not exist"):
        mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(map_path), scen_path=str(missing))


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        # Row 1 of the map is "..@@@....": x=3, y=1 is a wall.
        ("0\tsmall.map\t9\t6\t3\t1\t8\t5\t1", r"entry 2's start \(x=3, y=1\) is blocked on"),
        ("0\tsmall.map\t9\t6\t8\t5\t3\t1\t1", r"entry 2's goal \(x=3, y=1\) is blocked on"),
    ],
)
def test_a_scen_entry_on_a_wall_is_named(movingai_files, entry, match):
    map_path, scen_path = movingai_files
    lines = scen_path.read_text().splitlines()
    scen_path.write_text("\n".join([lines[0], lines[1], entry, *lines[2:]]) + "\n")
    env = mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(map_path), scen_path=str(scen_path))
    with pytest.raises(ConfigError, match=match) as error:
        env.reset(seed=0)
    assert "density" not in str(error.value) and "small.map.scen" in str(error.value)


def test_a_scen_goal_walled_off_from_its_start_is_named(tmp_path):
    map_path = tmp_path / "wall.map"
    map_path.write_text("type octile\nheight 3\nwidth 5\nmap\n..@..\n..@..\n..@..\n")
    scen_path = tmp_path / "wall.map.scen"
    scen_path.write_text("version 1\n0\twall.map\t5\t3\t0\t0\t4\t0\t1\n")
    env = mrpp_bench.make(
        "mrpp/MovingAI-v0", map_path=str(map_path), scen_path=str(scen_path), num_robots=1
    )
    with pytest.raises(ConfigError, match=r"entry 1's goal cannot be reached from its start"):
        env.reset(seed=0)


def test_a_scen_file_gives_the_robot_count_and_scen_offset_picks_its_entries(movingai_files):
    map_path, scen_path = movingai_files
    files = {"map_path": str(map_path), "scen_path": str(scen_path)}
    env = mrpp_bench.make("mrpp/MovingAI-v0", **files)
    assert env.config.num_robots == 5  # every entry of the file
    _, infos = env.reset(seed=0)
    assert infos["robot_0"]["cell"] == (0, 0) and infos["robot_4"]["cell"] == (2, 1)
    shifted = mrpp_bench.make("mrpp/MovingAI-v0", **files, scen_offset=2)
    assert shifted.config.num_robots == 3
    _, infos = shifted.reset(seed=0)
    # Entry 2 (0-based) starts at x=4, y=0 and ends at x=4, y=5.
    assert infos["robot_0"]["cell"] == (0, 4) and infos["robot_0"]["goal"] == (5, 4)
    two = mrpp_bench.make("mrpp/MovingAI-v0", **files, scen_offset=1, num_robots=2)
    _, infos = two.reset(seed=0)
    assert [infos[a]["cell"] for a in two.possible_agents] == [(0, 8), (0, 4)]
    with pytest.raises(ConfigError, match=r"5 entries but num_robots=3 from scen_offset=4"):
        mrpp_bench.make("mrpp/MovingAI-v0", **files, scen_offset=4, num_robots=3)
    with pytest.raises(ConfigError, match=r"scen_offset=5 is past the last entry .* 0\.\.4"):
        mrpp_bench.make("mrpp/MovingAI-v0", **files, scen_offset=5)
    with pytest.raises(ConfigError, match="scen_offset must be an integer >= 0"):
        mrpp_bench.make("mrpp/MovingAI-v0", **files, scen_offset=-1)
    with pytest.raises(ConfigError, match="there is no scen_path"):
        mrpp_bench.make("mrpp/MovingAI-v0", map_path=str(map_path), scen_offset=1)
