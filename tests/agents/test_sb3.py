"""stable-baselines3 through SuperSuit: each robot's end is its slot's done, padding never
carries reward, shaping telescopes, and PPO with parameter sharing learns on a small id."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO

import mrpp_bench
from mrpp_bench.agents.sb3 import POLICY_KWARGS, SB3Policy, make_vec_env
from mrpp_bench.baselines import make_policy
from tests.agents.held_out import robots_home

ENV_ID = "mrpp/Random-16x16-4r-v0"


def _play_both(seed: int, steps: int, shaping: float = 0.0, **overrides):
    """The vector env's single world beside the same env played directly, same actions."""
    vec = make_vec_env(ENV_ID, num_worlds=1, shaping=shaping, **overrides)
    vec.seed(seed)
    obs = vec.reset()
    env = mrpp_bench.make(ENV_ID, observation_dtype="uint8", **overrides)
    direct, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(steps):
        actions = rng.integers(0, 5, vec.num_envs)
        live = list(env.agents)
        before = {a: infos[a] for a in live}
        rewards, terms, truncs = {}, {}, {}
        if live:
            direct, rewards, terms, truncs, new = env.step(
                {a: int(actions[int(a.split("_")[1])]) for a in live}
            )
            infos.update(new)
        obs_next, vec_rewards, dones, vec_infos = vec.step(actions)
        rows.append(
            (live, before, direct, rewards, terms, truncs, obs_next, vec_rewards, dones, vec_infos)
        )
        obs = obs_next
        if not live:
            break
    return obs, rows


def test_arrival_is_the_robots_done_and_padding_is_zero():
    seen_arrival = seen_padding = False
    for seed in range(6):
        _, rows = _play_both(seed, 70)
        finished = set()
        for live, _, direct, rewards, terms, truncs, obs, vec_rewards, dones, infos in rows:
            if not live:  # the empty step that ends the world: every slot done
                assert dones.all()
                break
            for i in range(4):
                agent = f"robot_{i}"
                if agent in finished:  # padding: done, nothing earned
                    assert dones[i] and vec_rewards[i] == 0
                    assert not obs[i].any()
                    seen_padding = True
                    continue
                assert vec_rewards[i] == pytest.approx(rewards[agent])
                ended = terms[agent] or truncs[agent]
                assert dones[i] == ended
                if ended:
                    np.testing.assert_array_equal(infos[i]["terminal_observation"], direct[agent])
                    assert not obs[i].any()
                    assert infos[i].get("TimeLimit.truncated", False) == (
                        truncs[agent] and not terms[agent]
                    )
                    seen_arrival |= terms[agent]
                    finished.add(agent)
                else:
                    np.testing.assert_array_equal(obs[i], direct[agent])
    assert seen_arrival and seen_padding


def _distance(info) -> int:
    return abs(info["cell"][0] - info["goal"][0]) + abs(info["cell"][1] - info["goal"][1])


def test_shaping_telescopes_to_the_distance_covered():
    k = 0.1
    _, plain = _play_both(3, 70)
    _, shaped = _play_both(3, 70, shaping=k)
    for i in range(4):
        agent = f"robot_{i}"
        start = plain[0][1][agent]  # its info before the first step
        last = [row for row in plain if agent in row[3]][-1][9][i]  # its info of its last step
        gained = sum(s[7][i] - p[7][i] for s, p in zip(shaped, plain, strict=True))
        assert gained == pytest.approx(k * (_distance(start) - _distance(last)), abs=1e-5)


def test_vec_env_refuses_bad_arguments():
    with pytest.raises(ValueError, match="num_worlds"):
        make_vec_env(ENV_ID, num_worlds=0)
    with pytest.raises(ValueError, match="shaping"):
        make_vec_env(ENV_ID, shaping=-1.0)


def test_ppo_with_shared_parameters_beats_random_on_a_small_id():
    env = make_vec_env(ENV_ID, num_worlds=4, shaping=0.1)
    model = PPO(
        "CnnPolicy",
        env,
        policy_kwargs=POLICY_KWARGS,
        n_steps=64,
        batch_size=256,
        n_epochs=4,
        learning_rate=1e-3,
        gamma=0.95,
        ent_coef=0.01,
        seed=0,
        device="cpu",
    )
    model.learn(25_000)
    learned = robots_home(ENV_ID, SB3Policy(model, deterministic=False))
    random = robots_home(ENV_ID, make_policy("random"))
    assert learned > random + 0.25, (learned, random)


def test_lifelong_shaping_measures_both_distances_to_the_goal_held_before_the_step():
    k = 0.1
    lifelong = "mrpp/LifelongRandom-32x32-16r-v0"
    plain = make_vec_env(lifelong, num_worlds=1, max_steps=40)
    shaped = make_vec_env(lifelong, num_worlds=1, shaping=k, max_steps=40)
    plain.seed(4)
    shaped.seed(4)
    plain.reset()
    shaped.reset()
    infos = shaped.reset_infos
    before = [dict(i) for i in infos]
    rng = np.random.default_rng(0)
    arrivals = 0

    def toward(info) -> int:
        """Absolute action closing the larger gap to the goal (1 up, 2 down, 3 left, 4 right)."""
        (r, c), (gr, gc) = info["cell"], info["goal"]
        if abs(gr - r) >= abs(gc - c) and gr != r:
            return 1 if gr < r else 2
        return 3 if gc < c else 4 if gc > c else 0

    for _ in range(40):
        actions = np.array(
            [
                toward(b) if "cell" in b and rng.random() < 0.8 else int(rng.integers(5))
                for b in before
            ]
        )
        _, r_plain, _, _ = plain.step(actions)
        _, r_shaped, _, infos = shaped.step(actions)
        for i, info in enumerate(infos):
            if "cell" not in info or "cell" not in before[i]:
                continue
            old_goal = before[i]["goal"]
            d0 = abs(before[i]["cell"][0] - old_goal[0]) + abs(before[i]["cell"][1] - old_goal[1])
            d1 = abs(info["cell"][0] - old_goal[0]) + abs(info["cell"][1] - old_goal[1])
            assert r_shaped[i] - r_plain[i] == pytest.approx(k * (d0 - d1), abs=1e-5)
            arrivals += tuple(info["goal"]) != tuple(old_goal)
        before = [dict(i) for i in infos]
    assert arrivals > 0  # new goals were issued, so the rule was exercised


class _Recorder:
    """A stand-in model: keeps the batch ``predict`` gets and answers action 0 for each row."""

    def __init__(self):
        self.batches = []

    def predict(self, batch, deterministic=True):
        self.batches.append(batch)
        return np.zeros(len(batch), dtype=np.int64), None


@pytest.mark.parametrize("dtype", ["uint8", "float32"])
def test_the_sb3_policy_feeds_the_model_the_0_255_bytes_whatever_the_envs_dtype(dtype):
    """SB3 trained on ``uint8`` images (0/255, divided by 255 inside): a float env's 0/1
    observations reach the model as the same bytes a ``uint8`` env of the seed gives."""
    seed = 4
    reference, _ = mrpp_bench.make(ENV_ID, observation_dtype="uint8").reset(seed=seed)
    env = mrpp_bench.make(ENV_ID, observation_dtype=dtype)
    observations, infos = env.reset(seed=seed)
    assert next(iter(observations.values())).dtype == np.dtype(dtype)
    model = _Recorder()
    SB3Policy(model).act(observations, infos)
    [batch] = model.batches
    want = np.stack([reference[agent] for agent in observations])
    assert set(np.unique(want).tolist()) == {0, 255}
    assert batch.dtype == np.uint8
    assert np.array_equal(batch, want)


def test_sampled_actions_follow_the_episode_seed():
    from tests.agents.test_ppo import _sampled_actions

    model = PPO("CnnPolicy", make_vec_env(ENV_ID, num_worlds=1), policy_kwargs=POLICY_KWARGS)
    policy = SB3Policy(model, deterministic=False)
    first = _sampled_actions(policy, 5)
    assert _sampled_actions(policy, 5) == first
    assert _sampled_actions(SB3Policy(model, deterministic=False), 5) == first
    assert _sampled_actions(policy, 6) != first
