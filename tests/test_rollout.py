"""``mrpp_bench.rollout``: playing episodes sits below agents and experiments."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize("module", ["mrpp_bench.rollout", "mrpp_bench.agents.dqn"])
def test_playing_and_training_do_not_import_the_experiments_layer(module):
    code = (
        f"import sys, {module}, mrpp_bench.agents.policy\n"
        "print(sorted(m for m in sys.modules if m.startswith('mrpp_bench.experiments')))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_the_old_import_path_still_plays():
    from mrpp_bench import rollout
    from mrpp_bench.experiments import runner

    for name in ("run_episode", "play_lockstep", "play_seeded", "EpisodeResult", "PolicyError"):
        assert getattr(runner, name) is getattr(rollout, name)


class _Batched:
    """A batched policy (fork / act_together) acting at random, seeded per episode."""

    name = "batched"

    def fork(self):
        return _Batched()

    def reset(self, env, observations, infos, seed=None):
        import numpy as np

        self.env, self.rng = env, np.random.default_rng(seed)

    def act(self, observations, infos):
        return {a: int(self.rng.integers(5)) for a in self.env.agents}

    @staticmethod
    def act_together(policies, observations):
        return [p.act(o, None) for p, o in zip(policies, observations, strict=True)]


def test_lockstep_shares_each_call_among_the_robots_it_decided_for(monkeypatch):
    import itertools

    import mrpp_bench
    from mrpp_bench import rollout

    # A clock that moves 1 s per reading: each act_together call takes exactly 1 s.
    ticks = itertools.count()
    monkeypatch.setattr(rollout.time, "perf_counter", lambda: float(next(ticks)))
    make_env = lambda: mrpp_bench.make(  # noqa: E731
        "mrpp/Random-16x16-4r-v0", collision="terminate", max_steps=30
    )
    episodes = [(seed, None, seed) for seed in range(3)]
    results = rollout.play_lockstep(make_env, _Batched(), episodes, "x", slots=3)
    steps = [[m.steps for m in r.robots] for r in results]  # robots finish at different steps
    assert len({s for per in steps for s in per}) > 1
    horizon = max(s for per in steps for s in per)
    live_at = [sum(s > t for per in steps for s in per) for t in range(horizon)]
    for result, per in zip(results, steps, strict=True):
        for robot, n in zip(result.robots, per, strict=True):
            want = sum(1000.0 / live_at[t] for t in range(n))
            assert robot.decision_ms == pytest.approx(want), robot.agent
