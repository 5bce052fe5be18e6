"""``StackedEnvs``: the torch-free stepping of worlds of one config (``BatchedGridEnv`` wraps it;
its transitions are checked world by world in ``test_torchrl_batched.py``)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import mrpp_bench
from mrpp_bench.envs.stacked import StackedEnvs


def test_importing_and_stepping_it_needs_no_torch():
    code = (
        "import sys, numpy as np, mrpp_bench\n"
        "from mrpp_bench.envs.stacked import StackedEnvs\n"
        "envs = StackedEnvs([mrpp_bench.make('mrpp/Random-16x16-4r-v0') for _ in range(2)])\n"
        "envs.reset_world(0, 1); envs.reset_world(1, 2)\n"
        "envs.step(np.ones((2, 4), dtype=np.int64))\n"
        "print('torch' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_a_world_steps_as_its_own_env_and_an_idle_one_does_not_move():
    twins = [mrpp_bench.make("mrpp/Moving-16x16-4r-v0") for _ in range(2)]
    alone = mrpp_bench.make("mrpp/Moving-16x16-4r-v0")
    stacked = StackedEnvs(twins)
    stacked.reset_world(0, 5, {"map_seed": 9})
    stacked.reset_world(1, 6)
    alone.reset(seed=5, options={"map_seed": 9})
    idle = twins[1].world.positions.copy()
    # World 1's episode is over (no live robot): it is not stepped.
    twins[1].world.live[:] = False
    stacked.mask[1] = False
    rng = np.random.default_rng(0)
    for _ in range(10):
        actions = rng.integers(0, 5, size=(2, 4))
        live = list(alone.agents)
        rewards = stacked.step(actions)
        _, want, *_ = alone.step({a: int(actions[0, int(a.split("_")[1])]) for a in live})
        got = {a: rewards[0, int(a.split("_")[1])] for a in live}
        assert got == pytest.approx(want)
        assert np.array_equal(twins[0].world.positions, alone.world.positions)
        assert twins[0].agents == alone.agents
    assert np.array_equal(twins[1].world.positions, idle)


def test_bad_worlds_and_shaping_are_refused_by_name():
    with pytest.raises(ValueError, match="at least one env"):
        StackedEnvs([])
    with pytest.raises(ValueError, match="positive weight"):
        StackedEnvs([mrpp_bench.make("mrpp/Random-16x16-4r-v0")], shaping=-1)


def test_shaping_rewards_each_step_closer_to_the_goal_and_charges_each_step_away():
    """Per step and robot, shaped minus plain reward is ``k * (d_before - d_after)``, ``d``
    the Manhattan distance to the goal, recomputed here from the positions (positive for a
    step towards the goal)."""
    k = 0.5
    plain = StackedEnvs([mrpp_bench.make("mrpp/Random-16x16-4r-v0") for _ in range(2)])
    shaped = StackedEnvs([mrpp_bench.make("mrpp/Random-16x16-4r-v0") for _ in range(2)], k)
    for envs in (plain, shaped):
        envs.reset_world(0, 3)
        envs.reset_world(1, 4)
    rng = np.random.default_rng(0)
    signs = set()
    for _ in range(15):
        actions = rng.integers(0, 5, size=(2, 4))
        live = shaped.mask.copy()
        worlds = [env.world for env in shaped.envs]
        before = np.stack([np.abs(w.positions - w.goals).sum(-1) for w in worlds])
        gained = shaped.step(actions) - plain.step(actions)
        after = np.stack([np.abs(w.positions - w.goals).sum(-1) for w in worlds])
        np.testing.assert_allclose(gained[live], k * (before - after)[live])
        signs |= set(np.sign(gained[live]).tolist())
    assert {-1.0, 1.0} <= signs  # steps towards the goal and away from it both happened
