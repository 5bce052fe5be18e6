"""Every registered id through TorchRL's ``PettingZooWrapper`` (the ``learn`` extra).

The wrapper arguments are the ones the env docstring and the README give: robots finish at
different times, so the episode may only end when the last robot is done.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import mrpp_bench
from mrpp_bench.core.search import bfs_distances
from mrpp_bench.core.world import DIRECTIONS, direction_to_relative
from mrpp_bench.envs.registration import PRESETS
from mrpp_bench.envs.torchrl_env import GROUP
from tests.envs.test_registered_envs import IDS, make_any

# TorchRL warns on every PettingZoo version but the one it was tested with; only that warning.
pytestmark = pytest.mark.filterwarnings(
    r"ignore:PettingZoo in TorchRL is tested using version == 1\.24\.3:UserWarning"
)


@pytest.fixture(autouse=True)
def one_torch_thread():
    # Two threads on a busy 2-core machine are far slower than one (docs: torchrl notes).
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_default_group_map_names_the_group_robot_as_the_suite_does():
    env = wrap(mrpp_bench.make("mrpp/Random-16x16-4r-v0"))
    assert list(env.group_map) == [GROUP] == ["robot"]


def wrap(raw, seed=0):
    return PettingZooWrapper(
        raw,
        use_mask=True,
        categorical_actions=True,
        done_on_any=False,
        seed=seed,
    )


def greedy_policy(raw, seed):
    """Mostly a step down the robot's BFS distance to its goal, sometimes a random move, so that
    robots arrive (at different times) and deadlocks break up."""
    rng = np.random.default_rng(seed)
    distances = {}

    def policy(td):
        world = raw.world
        actions = np.zeros(world.num_robots, dtype=np.int64)
        for i in np.flatnonzero(world.live).tolist():
            goal = tuple(world.goals[i].tolist())
            if (id(world), goal) not in distances:
                distances[id(world), goal] = bfs_distances(world.obstacles, goal)
            dist = distances[id(world), goal]
            r, c = world.positions[i].tolist()
            down = [
                d
                for d, (dr, dc) in enumerate(DIRECTIONS.tolist())
                if 0 <= r + dr < world.height
                and 0 <= c + dc < world.width
                and 0 <= dist[r + dr, c + dc] < dist[r, c]
            ]
            move = int(rng.choice(down)) if down and rng.random() > 0.2 else int(rng.integers(4))
            if raw.config.action_set == "relative":
                actions[i] = direction_to_relative(np.array([move]), world.headings[i : i + 1])[0]
            else:
                actions[i] = move + 1
        td.set((GROUP, "action"), torch.as_tensor(actions))
        return td

    return policy


#: The ids with more than 64 robots take 5-20 s each through the wrapper: `make test-slow`.
WRAPPED_IDS = [
    pytest.param(env_id, marks=pytest.mark.slow)
    if env_id in PRESETS and PRESETS[env_id].config.num_robots > 64
    else env_id
    for env_id in IDS
]


@pytest.mark.parametrize("env_id", WRAPPED_IDS)
def test_check_env_specs(env_id, movingai_files):
    env = wrap(make_any(env_id, movingai_files))
    check_env_specs(env, seed=0)
    n = len(env.possible_agents)
    assert env.full_action_spec[GROUP, "action"].shape == (n,)
    assert env.full_done_spec[GROUP, "done"].shape == (n, 1)


@pytest.mark.parametrize("env_id", WRAPPED_IDS)
def test_whole_episode_with_robots_finishing_at_different_times(env_id, movingai_files):
    # Fewer steps keep the 64-robot ids fast; they still end by arrivals and truncation.
    overrides = {"max_steps": 40} if PRESETS[env_id].config.num_robots > 16 else {}
    raw = make_any(env_id, movingai_files, **overrides)
    max_steps = raw.config.max_steps
    env = wrap(raw)
    td = env.rollout(max_steps + 10, policy=greedy_policy(raw, seed=0))

    root_done = td["next", "done"].reshape(-1)
    assert root_done[-1] and not root_done[:-1].any(), "the rollout ends at the root done"
    assert len(td) <= max_steps
    done = td["next", GROUP, "done"][..., 0]  # [T, n]
    assert done[-1].all(), "the root is done when every robot is"
    assert not done[:-1].all(dim=1).any()
    if raw.config.on_goal == "next":
        # Lifelong: every robot runs to the time limit, arriving at goals on the way.
        assert len(td) == max_steps and not done[:-1].any()
        assert raw.world.goals_reached.sum() > 0
        return
    if raw.config.on_goal == "nothing":
        # Classical MAPF: every robot runs to the end together (solved or truncated),
        # standing on and leaving goals on the way.
        assert not done[:-1].any()
        assert raw.world.goals_reached.sum() > 0
        assert len(td) == max_steps or raw.world.reached.all()
        return
    # Some robot is done at a step where another one is still going.
    assert (done.any(dim=1) & ~done.all(dim=1)).any()
    finish = done.int().argmax(dim=0)
    assert finish.min() < finish.max()
    # The env agrees: robots arrived, and the arrival steps are the wrapper's finish steps.
    reached = raw.world.reached
    assert reached.any()
    steps = torch.as_tensor(raw.world.steps)
    assert torch.equal(finish + 1, steps)
    # Finished robots are masked out from the step after they finish.
    mask = td["next", GROUP, "mask"]
    assert not (mask & done).any()
