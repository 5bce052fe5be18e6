"""``BatchedGridEnv`` (the ``learn`` extra): specs, transitions identical to TorchRL's
``PettingZooWrapper`` world by world, partial resets, and a collector over it."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch
from tensordict import TensorDictBase
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import mrpp_bench
from mrpp_bench.envs.torchrl_env import GROUP, BatchedGridEnv

# torchrl 0.15 deprecates its own weight updaters when torchrl.collectors is first imported.
with warnings.catch_warnings():
    warnings.filterwarnings(
        "ignore",
        r"Creating \w+ which inherits from WeightUpdaterBase is deprecated",
        DeprecationWarning,
    )
    from torchrl.collectors import Collector

# TorchRL warns on every PettingZoo version but the one it was tested with; only that warning.
pytestmark = pytest.mark.filterwarnings(
    r"ignore:PettingZoo in TorchRL is tested using version == 1\.24\.3:UserWarning"
)

FLAGS = ("done", "terminated", "truncated")


@pytest.fixture(autouse=True)
def one_torch_thread():
    # Two threads on a busy 2-core machine are far slower than one (docs: torchrl notes).
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def wrapper(env_id: str, seed: int, **overrides) -> PettingZooWrapper:
    """The interoperable path, with its default group map (``robot_i`` -> group ``robot``)."""
    return PettingZooWrapper(
        mrpp_bench.make(env_id, **overrides),
        use_mask=True,
        categorical_actions=True,
        done_on_any=False,
        seed=seed,
    )


@pytest.mark.parametrize(
    "env_id", ["mrpp/PaperStatic-v0", "mrpp/PaperDynamic-v0", "mrpp/Random-16x16-4r-v0"]
)
def test_check_env_specs(env_id):
    env = BatchedGridEnv(env_id, num_worlds=3, seed=0)
    check_env_specs(env, seed=0)
    n = env.num_robots
    obs_spec = env.observation_spec[GROUP, "observation"]
    assert obs_spec.dtype == torch.uint8 and obs_spec.shape == (3, n, *env.obs_shape)
    assert env.full_action_spec[GROUP, "action"].shape == (3, n)
    assert env.full_done_spec["done"].shape == (3, 1)
    assert env.full_done_spec[GROUP, "done"].shape == (3, n, 1)
    assert env.full_reward_spec[GROUP, "reward"].shape == (3, n, 1)


def assert_same_state(b: TensorDictBase, a: list, keys, where: str) -> None:
    """World ``i`` of the batched tensordict ``b`` equals the wrapper tensordict ``a[i]``."""
    for i, td in enumerate(a):
        for key in keys:
            got, want = b.get(key)[i], td.get(key)
            if key[-1] == "observation":
                got = got.float()  # uint8 here, the env's float32 0/1 there
            assert got.dtype == want.dtype, (where, i, key)
            assert torch.equal(got, want), (where, i, key)


# Small maps and short episodes so that random robots arrive at different times, worlds truncate
# and reset (the seeds below cover each at least once, the root-flag quirk included).
EQUIVALENCE_CASES = [
    ("mrpp/Random-16x16-4r-v0", {"height": 8, "width": 8, "max_steps": 16}, 80),
    ("mrpp/PaperDynamic-v0", {"height": 6, "width": 6, "max_blocks": 2, "max_steps": 16}, 80),
    # Random-walk obstacles (their draws), a varying count of them, arrived robots staying as
    # obstacles and collisions ending a robot, on a non-square map.
    (
        "mrpp/Moving-16x16-4r-v0",
        {
            "height": 7,
            "width": 9,
            "num_moving": (1, 3),
            "on_goal": "stay",
            "collision": "terminate",
            "max_steps": 16,
        },
        120,
    ),
    # Lifelong: arrivals give new goals (their own streams) and score on the goal reached,
    # with the study's reward scaled by the steps since the goal's issue.
    (
        "mrpp/Moving-16x16-4r-v0",
        {"height": 6, "width": 7, "on_goal": "next", "reward": "paper_astar", "max_steps": 24},
        96,
    ),
    # The guidance channels: a local view with lifelong goals (new goals, new distance maps)
    # and the study's global view with removal (the robots decided for are a subset).
    (
        "mrpp/Random-16x16-4r-v0",
        {"height": 8, "width": 9, "on_goal": "next", "guidance": "cost_to_go", "max_steps": 24},
        72,
    ),
    (
        "mrpp/PaperDynamic-v0",
        {"height": 6, "width": 6, "max_blocks": 2, "max_steps": 16, "guidance": "cost_to_go"},
        80,
    ),
    # Classical MAPF: robots leave and retake their goals (rewards taken back), everyone
    # ends together, solved or truncated; with the study's reward and a moving obstacle.
    (
        "mrpp/Random-16x16-4r-v0",
        {"height": 2, "width": 3, "num_robots": 2, "on_goal": "nothing", "max_steps": 12},
        96,
    ),
    (
        "mrpp/Moving-16x16-4r-v0",
        {
            "height": 3,
            "width": 3,
            "num_robots": 2,
            "num_moving": 1,
            "on_goal": "nothing",
            "reward": "paper_astar",
            "max_steps": 16,
        },
        96,
    ),
]


@pytest.mark.parametrize(("env_id", "overrides", "steps"), EQUIVALENCE_CASES)
def test_transitions_identical_to_pettingzoo_wrapper(env_id, overrides, steps):
    num_worlds, seed = 4, 3
    batched = BatchedGridEnv(env_id, num_worlds=num_worlds, seed=seed, **overrides)
    wrapped = [wrapper(env_id, seed + i, **overrides) for i in range(num_worlds)]
    n = batched.num_robots
    obs_keys = [(GROUP, "observation"), (GROUP, "mask")]
    flag_keys = [(k,) for k in FLAGS] + [(GROUP, k) for k in FLAGS]
    next_keys = [("next", *k) for k in [*obs_keys, (GROUP, "reward"), *flag_keys]]

    td_b = batched.reset()
    td_a = [env.reset() for env in wrapped]
    assert_same_state(td_b, td_a, [*obs_keys, *flag_keys], "reset")

    generator = torch.Generator().manual_seed(0)
    arrival_among_live = truncation = world_resets = quirk = lifelong_arrivals = solved = 0
    for t in range(steps):
        actions = torch.randint(0, 5, (num_worlds, n), generator=generator)
        td_b.set((GROUP, "action"), actions)
        for i, td in enumerate(td_a):
            td.set((GROUP, "action"), actions[i].clone())
        out_b, td_b = batched.step_and_maybe_reset(td_b)
        pairs = [env.step_and_maybe_reset(td) for env, td in zip(wrapped, td_a, strict=True)]
        out_a = [out for out, _ in pairs]
        td_a = [td for _, td in pairs]
        assert_same_state(out_b, out_a, next_keys, f"step {t}")
        assert_same_state(td_b, td_a, [*obs_keys, *flag_keys], f"after reset, step {t}")

        # What the run went through (from the per-robot flags of robots live when acting).
        acting = out_b[GROUP, "mask"]
        done = out_b["next", GROUP, "done"][..., 0]
        term = out_b["next", GROUP, "terminated"][..., 0]
        trunc = out_b["next", GROUP, "truncated"][..., 0]
        still_live = out_b["next", GROUP, "mask"]
        arrival_among_live += int(((acting & term & ~trunc).any(1) & still_live.any(1)).sum())
        truncation += int((acting & trunc & ~term).sum())
        solved += int(((acting & term & ~trunc) | ~acting).all(1).sum())
        world_resets += int(out_b["next", "done"].sum())
        # A robot arrived on the last step while another was truncated: root done only.
        root = [out_b["next", k][:, 0] for k in FLAGS]
        quirk += int((root[0] & ~root[1] & ~root[2]).sum())
        # A shaped step earns at most 0.3; more is an arrival (lifelong: no robot finishes).
        lifelong_arrivals += int((out_b["next", GROUP, "reward"][..., 0] > 0.3).sum())
        # Padding: robots done before the step.
        padded = ~acting
        assert not out_b["next", GROUP, "reward"][padded].any()
        assert not out_b["next", GROUP, "observation"][padded].any()
        assert done[padded].all() and term[padded].all() and trunc[padded].all()

    assert truncation > 0, "no robot was truncated"
    assert world_resets > num_worlds, "too few world resets"
    if overrides.get("on_goal") == "next":
        assert lifelong_arrivals > 5, "too few lifelong arrivals"
        assert arrival_among_live == 0, "a lifelong robot finished on arrival"
        return
    if overrides.get("on_goal") == "nothing":
        assert solved > 0, "no classical episode was solved"
        if overrides.get("collision") != "terminate":
            assert arrival_among_live == 0, "a classical robot finished before the others"
        return
    assert arrival_among_live > 0, "no robot finished while another was live"
    if overrides.get("collision") != "terminate":  # there, few robots live to the time limit
        assert quirk > 0, "no episode ended with an arrival and a truncation at once"


def test_set_seed_rebases_like_the_wrapper():
    env_id, overrides = "mrpp/Random-16x16-4r-v0", {"max_steps": 16}
    batched = BatchedGridEnv(env_id, num_worlds=3, seed=0, **overrides)
    wrapped = [wrapper(env_id, 0, **overrides) for _ in range(3)]
    keys = [(GROUP, "observation"), (GROUP, "mask")]
    batched.set_seed(11)
    for i, env in enumerate(wrapped):
        env.set_seed(11 + i)
    assert_same_state(batched.reset(), [env.reset() for env in wrapped], keys, "set_seed")
    # And the sequence goes on identically.
    assert_same_state(batched.reset(), [env.reset() for env in wrapped], keys, "next reset")


def test_partial_reset_resets_only_done_worlds():
    env = BatchedGridEnv("mrpp/Random-16x16-4r-v0", num_worlds=3, seed=0, max_steps=16)
    td = env.reset()
    episodes = [e.world for e in env.envs]
    # Nothing to reset: the current state comes back, a new TensorDict.
    reset = torch.zeros(3, 1, dtype=torch.bool)
    arg = td.clone().set("_reset", reset).set((GROUP, "_reset"), torch.ones(3, 4, 1, dtype=bool))
    out = env.reset(arg.clone())
    assert [e.world for e in env.envs] == episodes
    assert torch.equal(out[GROUP, "observation"], td[GROUP, "observation"])
    # Only world 1.
    reset[1] = True
    out = env._reset(td.clone().set("_reset", reset))
    assert out is not td
    worlds = [e.world for e in env.envs]
    assert worlds[0] is episodes[0] and worlds[2] is episodes[2] and worlds[1] is not episodes[1]
    assert torch.equal(out[GROUP, "observation"][0], td[GROUP, "observation"][0])
    assert out[GROUP, "mask"].all()


def test_collector_frames_have_mask_semantics():
    torch.manual_seed(0)  # the Collector's policy=None draws from torch's global generator
    num_worlds, frames_per_batch = 4, 4 * 40
    env = BatchedGridEnv("mrpp/Random-16x16-4r-v0", num_worlds=num_worlds, seed=0, max_steps=12)
    collector = Collector(
        env,
        policy=None,
        frames_per_batch=frames_per_batch,
        total_frames=2 * frames_per_batch,
        auto_register_policy_transforms=False,
    )
    episode_ends = padding_rows = 0
    n, obs_shape = env.num_robots, env.obs_shape
    for batch in collector:
        assert batch.batch_size == (num_worlds, frames_per_batch // num_worlds)
        assert batch[GROUP, "observation"].shape == (*batch.shape, n, *obs_shape)
        assert batch[GROUP, "observation"].dtype == torch.uint8
        assert batch[GROUP, "action"].shape == (*batch.shape, n)
        assert batch["next", GROUP, "reward"].shape == (*batch.shape, n, 1)
        assert batch["next", "done"].shape == (*batch.shape, 1)
        acting = batch[GROUP, "mask"]
        padded = ~acting
        padding_rows += int(padded.sum())
        assert not batch["next", GROUP, "reward"][padded].any()
        assert not batch["next", GROUP, "observation"][padded].any()
        for key in FLAGS:
            assert batch["next", GROUP, key][padded].all()
        # A robot leaves the mask exactly when it is done.
        done = batch["next", GROUP, "done"][..., 0]
        assert torch.equal(batch["next", GROUP, "mask"], acting & ~done)
        # After a world's episode ends, the next row is a fresh episode: every robot acts.
        root_done = batch["next", "done"][..., 0]
        episode_ends += int(root_done.sum())
        assert acting[:, 1:][root_done[:, :-1]].all()
        # Within an episode a finished robot stays out: its world is not reset for it.
        same_episode = ~root_done[:, :-1, None].expand(-1, -1, n)
        assert not acting[:, 1:][same_episode & ~acting[:, :-1]].any()
        assert torch.equal(batch["next", "done"][..., 0], done.all(-1))
    collector.shutdown()
    assert episode_ends >= 2 * num_worlds
    assert padding_rows > 0, "no robot finished before its world"


def test_import_mrpp_bench_does_not_import_torch():
    code = "import sys, mrpp_bench, mrpp_bench.envs; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
    from mrpp_bench.envs import BatchedGridEnv as lazy

    assert lazy is BatchedGridEnv


def test_type_checks_on_request_give_the_same_steps():
    # `_step_proc_data` is skipped for speed; with `run_type_checks` TorchRL's own runs and
    # its checks pass on every step.
    fast = BatchedGridEnv("mrpp/PaperStatic-v0", num_worlds=3, seed=5, max_steps=12)
    checked = BatchedGridEnv("mrpp/PaperStatic-v0", num_worlds=3, seed=5, max_steps=12)
    checked.run_type_checks = True
    generator = torch.Generator().manual_seed(0)
    actions = [torch.randint(0, 5, (3, 4), generator=generator) for _ in range(30)]
    runs = []
    for env in (fast, checked):
        td, steps = env.reset(), []
        for action in actions:
            td[GROUP, "action"] = action
            stepped, td = env.step_and_maybe_reset(td)
            steps.append(stepped["next"].clone())
        runs.append(steps)
    for step_fast, step_checked in zip(*runs, strict=True):
        assert (step_fast == step_checked).all()


def test_a_world_reset_outside_the_batched_env_is_named():
    env = BatchedGridEnv("mrpp/Random-16x16-4r-v0", num_worlds=2, seed=0, max_steps=12)
    td = env.reset()
    env.envs[1].reset(seed=5)  # behind the batched env's back: its stack holds the old world
    td.set((GROUP, "action"), torch.zeros(2, env.num_robots, dtype=torch.int64))
    with pytest.raises(RuntimeError, match=r"world 1 was reset outside BatchedGridEnv"):
        env.step(td)


def test_a_copied_batched_env_steps_its_own_worlds():
    """copy.deepcopy (and pickle) copy the worlds' views as arrays: the copy views them again,
    so its worlds follow its own steps and the original's do not move."""
    import copy

    env = BatchedGridEnv("mrpp/PaperDynamic-v0", num_worlds=2, seed=0, height=8, width=9)
    td = env.reset()
    twin = copy.deepcopy(env)
    before = env.envs[0].world.steps.copy()
    for _ in range(3):  # no world finishes in 3 steps (max_steps 256): no world is reset
        td.set((GROUP, "action"), torch.zeros(2, twin.num_robots, dtype=torch.int64))
        td = twin.step(td)["next"]
    for i in range(2):
        world = twin.envs[i].world
        assert world is twin.stack.worlds[i]
        assert np.shares_memory(world.positions, twin.stack.positions)
        assert (world.steps[world.live] == 3).all()
        assert np.array_equal(world.steps, twin.stack.steps[i])
    assert np.array_equal(env.envs[0].world.steps, before)


def test_worlds_made_by_the_caller_must_be_plain_envs_of_one_config():
    from supersuit import clip_reward_v0

    same = [mrpp_bench.make("mrpp/Random-16x16-4r-v0") for _ in range(2)]
    env = BatchedGridEnv("mrpp/Random-16x16-4r-v0", envs=same, seed=3)
    assert env.num_worlds == 2 and env.envs == same
    mixed = [same[0], mrpp_bench.make("mrpp/Random-16x16-4r-v0", max_steps=9)]
    with pytest.raises(ValueError, match="one config, without wrappers"):
        BatchedGridEnv("mrpp/Random-16x16-4r-v0", envs=mixed)
    wrapped = [clip_reward_v0(mrpp_bench.make("mrpp/Random-16x16-4r-v0"))]
    with pytest.raises(ValueError, match="one config, without wrappers"):
        BatchedGridEnv("mrpp/Random-16x16-4r-v0", envs=wrapped)
