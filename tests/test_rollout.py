"""``mrpp_bench.rollout``: playing episodes sits below agents and experiments."""

from __future__ import annotations

import subprocess
import sys
from typing import ClassVar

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


@pytest.mark.parametrize("batched", ["act_together", "act_stacked"])
def test_lockstep_shares_each_call_among_the_robots_it_decided_for(monkeypatch, batched):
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
    policy = _Batched() if batched == "act_together" else _Stacked()
    results = rollout.play_lockstep(make_env, policy, episodes, "x", slots=3)
    steps = [[m.steps for m in r.robots] for r in results]  # robots finish at different steps
    assert len({s for per in steps for s in per}) > 1
    horizon = max(s for per in steps for s in per)
    live_at = [sum(s > t for per in steps for s in per) for t in range(horizon)]
    for result, per in zip(results, steps, strict=True):
        for robot, n in zip(result.robots, per, strict=True):
            want = sum(1000.0 / live_at[t] for t in range(n))
            assert robot.decision_ms == pytest.approx(want), robot.agent


class _Stacked(_Batched):
    """``_Batched`` that also acts on stacked arrays, drawing as ``act`` does."""

    def fork(self):
        return _Stacked()

    @staticmethod
    def act_stacked(policies, observations, live):
        import numpy as np

        actions = np.zeros(live.shape, dtype=np.int64)
        for k, policy in enumerate(policies):
            for robot in np.flatnonzero(live[k]):
                actions[k, robot] = int(policy.rng.integers(5))
        return actions


@pytest.mark.parametrize(
    ("env_id", "overrides"),
    [
        ("mrpp/PaperDynamic-v0", {"max_steps": 40}),  # relative actions, moving obstacles
        ("mrpp/Moving-16x16-4r-v0", {"collision": "terminate", "guidance": "cost_to_go"}),
        ("mrpp/LifelongRandom-32x32-16r-v0", {"max_steps": 30}),  # new goals on arrival
        ("mrpp/Random-16x16-4r-v0", {"on_goal": "stay", "density": 0.0, "max_steps": 40}),
    ],
)
def test_the_stacked_path_gives_the_rows_of_one_episode_at_a_time(env_id, overrides):
    """``play_lockstep`` through one ``BatchedGridEnv`` (a policy with ``act_stacked``) writes
    every row ``run_episode`` writes through PettingZoo, timing aside; with more episodes than
    slots, so worlds start new episodes (with map seeds) while others play."""
    import mrpp_bench
    from mrpp_bench import rollout

    make_env = lambda: mrpp_bench.make(env_id, **overrides)  # noqa: E731
    episodes = [(seed, {"map_seed": 90 + seed // 2}, 1000 + seed) for seed in range(7)]
    assert rollout.plays_stacked(_Stacked()) and not rollout.plays_stacked(_Batched())
    stacked = rollout.play_lockstep(make_env, _Stacked(), episodes, env_id, slots=3)
    env = make_env()
    timing = {"decision_ms", "episode_decision_ms"}
    paths = set()
    for (seed, options, policy_seed), got in zip(episodes, stacked, strict=True):
        want = rollout.run_episode(
            env, _Batched(), seed, env_id=env_id, options=options, policy_seed=policy_seed
        )
        for a, b in zip(got.rows(), want.rows(), strict=True):
            assert _same_with_nan(a, b, timing), (seed, a, b)
        paths.add(tuple(row["cells_visited"] for row in got.rows()))
    assert len(paths) > 1  # the episodes differ


def _same_with_nan(a, b, skip):
    return all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in b if k not in skip) and set(
        a
    ) == set(b)


def test_envs_the_stack_cannot_hold_play_through_pettingzoo(monkeypatch):
    """``uint8`` observations (0/255: not the stack's 0/1 bytes) take the PettingZoo path."""
    import mrpp_bench
    from mrpp_bench import rollout

    def refuse(policies, observations, live):
        raise AssertionError("the stacked path was taken")

    monkeypatch.setattr(_Stacked, "act_stacked", staticmethod(refuse))
    make_env = lambda: mrpp_bench.make(  # noqa: E731
        "mrpp/Random-16x16-4r-v0", observation_dtype="uint8", max_steps=20
    )
    episodes = [(seed, None, seed) for seed in range(3)]
    results = rollout.play_lockstep(make_env, _Stacked(), episodes, "x", slots=2)
    assert [r.seed for r in results] == [0, 1, 2]
    with pytest.raises(AssertionError, match="stacked path"):
        rollout.play_lockstep(
            lambda: mrpp_bench.make("mrpp/Random-16x16-4r-v0"), _Stacked(), episodes, "x", slots=2
        )


@pytest.mark.parametrize(
    ("env_id", "overrides", "methods"),
    [
        ("mrpp/PaperDynamic-v0", {"max_steps": 60}, ("astar", "dstar_lite", "pibt_state")),
        ("mrpp/Moving-16x16-4r-v0", {"collision": "terminate"}, ("prioritized", "pibt", "random")),
        ("mrpp/LifelongRandom-32x32-16r-v0", {"max_steps": 30}, ("windowed", "pibt")),
        ("mrpp/Random-16x16-4r-v0", {"on_goal": "stay"}, ("lacam", "cost_to_go", "astar")),
    ],
)
def test_planners_in_stacked_worlds_give_the_rows_of_one_episode_at_a_time(
    env_id, overrides, methods
):
    """``play_episodes`` plays the suite's planners in the worlds of one ``BatchedGridEnv`` (a
    copy of the policy each): every row, planner counters and searched cells included, is the
    one ``run_episode`` writes through PettingZoo, timing aside."""
    import mrpp_bench
    from mrpp_bench import rollout
    from mrpp_bench.baselines.policies import make_policy

    make_env = lambda: mrpp_bench.make(env_id, **overrides)  # noqa: E731
    episodes = [(seed, {"map_seed": 50 + seed // 2}, 7 + seed) for seed in range(20)]
    timing = {"decision_ms", "episode_decision_ms", "solver_ms"}
    calls = []
    step = rollout.EpisodePlay.step
    for method in methods:
        policy = make_policy(method)
        rollout.EpisodePlay.step = lambda *a, **k: calls.append(1) or step(*a, **k)
        try:
            stacked = rollout.play_episodes(make_env, policy, episodes, env_id)
        finally:
            rollout.EpisodePlay.step = step
        assert not calls  # no PettingZoo step
        env = make_env()
        for (seed, options, policy_seed), got in zip(episodes, stacked, strict=True):
            want = rollout.run_episode(
                env, policy, seed, env_id=env_id, options=options, policy_seed=policy_seed
            )
            for a, b in zip(got.rows(), want.rows(), strict=True):
                assert _same_with_nan(a, b, timing), (method, seed, a, b)


class _Watcher:
    """Waits a step, then moves right, and so on; logs (in the class: evaluation plays a copy)
    every observation it is given, or ``None`` when the mapping was empty."""

    name = "watcher"
    log: ClassVar[list] = []

    def __init__(self, reads=True):
        self.reads_observations = reads

    def reset(self, env, observations, infos, seed=None):
        self.env = env

    def act(self, observations, infos):
        if len(observations) == 0:
            _Watcher.log.append(None)
        else:
            _Watcher.log.append({a: observations[a].copy() for a in self.env.agents})
        return {a: 4 if len(_Watcher.log) % 2 else 0 for a in self.env.agents}


@pytest.mark.parametrize("seed", [0, 1])
def test_stacked_play_hands_observations_to_methods_that_read_them_and_none_to_the_rest(
    seed, monkeypatch
):
    """A policy that reads observations (the default) gets in stacked worlds the ones the
    PettingZoo env hands out, step by step; one that declares ``reads_observations = False``
    gets an empty mapping every step, and no observation is built for it. (Stacked worlds
    play the suite's own methods: this one is taken for one.)"""
    import numpy as np

    import mrpp_bench
    from mrpp_bench import rollout
    from mrpp_bench.envs import stacked as stacked_module

    env_id = "mrpp/PaperDynamic-v0"
    make_env = lambda: mrpp_bench.make(env_id, max_steps=12)  # noqa: E731
    monkeypatch.setattr(rollout, "_is_ours", lambda policy: True)
    _Watcher.log = []
    rollout.run_episode(make_env(), _Watcher(), seed, env_id=env_id, policy_seed=seed)
    want, _Watcher.log = _Watcher.log, []
    rollout.play_episodes(make_env, _Watcher(), [(seed, None, seed)], env_id, stacked=True)
    got, _Watcher.log = _Watcher.log, []
    assert len(want) == len(got) > 2
    for a, b in zip(got, want, strict=True):
        assert a.keys() == b.keys()
        for agent in b:
            assert a[agent].dtype == b[agent].dtype
            np.testing.assert_array_equal(a[agent], b[agent])
    built = []
    build = stacked_module.ObservationBuilder.build_stacked
    stacked_module.ObservationBuilder.build_stacked = lambda *a: built.append(1) or build(*a)
    try:
        blind = _Watcher(reads=False)
        rollout.play_episodes(make_env, blind, [(seed, None, seed)], env_id, stacked=True)
    finally:
        stacked_module.ObservationBuilder.build_stacked = build
    assert _Watcher.log == [None] * len(want) and not built
