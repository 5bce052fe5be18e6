"""DQfD's parts: the margin loss by hand, n-step targets, prioritized replay, the demo recipe."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Categorical, Composite
from torchrl.modules import QValueModule
from torchrl.objectives import HardUpdate

from mrpp_bench.agents import dqfd
from mrpp_bench.agents.config import TrainConfigError, build_config, load_train_config
from mrpp_bench.agents.dqfd import (
    ACTION,
    EXPERT,
    LABELLED,
    MASK,
    OBS,
    ONE_STEP,
    REWARD,
    STEPS,
    TERMINATED,
    DQfDLoss,
    NStepFrames,
    frame_priorities,
    margin_loss,
)
from mrpp_bench.agents.replay import ProportionalSampler, make_replay_buffer
from tests.agents.conftest import TINY

ACTIONS = 3


def test_margin_loss_by_hand():
    q = torch.tensor([[1.0, 2.0, 0.5], [1.0, 2.0, 0.5], [1.0, 1.5, 1.4]])
    expert = torch.tensor([1, 0, 1])
    # Row 0: the expert's action leads by 1.0 >= 0.8: zero. Row 1: max(1.0, 2.8, 1.3) - 1.0.
    # Row 2: max(1.8, 1.5, 2.2) - 1.5.
    assert margin_loss(q, expert, 0.8).tolist() == pytest.approx([0.0, 1.8, 0.7])
    assert margin_loss(q, expert, 0.0).tolist() == pytest.approx([0.0, 1.0, 0.0])


class FirstEntries(torch.nn.Module):
    """Q values = the first ``ACTIONS`` entries of each robot's observation (times a weight)."""

    def __init__(self) -> None:
        super().__init__()
        self.scale = torch.nn.Parameter(torch.ones(()))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return observation.flatten(-3)[..., :ACTIONS].float() * self.scale


def make_loss(**kwargs) -> DQfDLoss:
    spec = Composite({"robot": Composite({"action": Categorical(ACTIONS, shape=(2,))}, shape=(2,))})
    actor = TensorDictSequential(
        TensorDictModule(FirstEntries(), in_keys=[OBS], out_keys=[("robot", "action_value")]),
        QValueModule(
            action_value_key=("robot", "action_value"),
            out_keys=[ACTION, ("robot", "action_value"), ("robot", "chosen_action_value")],
            spec=spec,
            action_space="categorical",
        ),
    )
    loss = DQfDLoss(actor, action_space=spec["robot", "action"], gamma=0.5, **kwargs)
    HardUpdate(loss, value_network_update_interval=1)
    return loss


def frames(q_now, q_next, expert, mask, labelled, reward=0.0, terminated=False):
    """A batch of 2 frames of 2 robots whose observations hold the given Q values."""

    def obs(values):
        out = torch.zeros(2, 2, 1, 1, 4)
        out[..., :ACTIONS] = torch.tensor(values, dtype=torch.float32).reshape(2, 2, 1, 1, ACTIONS)
        return out

    return TensorDict(
        {
            OBS: obs(q_now),
            ACTION: torch.zeros(2, 2, dtype=torch.int64),
            MASK: torch.tensor(mask),
            EXPERT: torch.tensor(expert),
            LABELLED: torch.tensor(labelled),
            "next": {
                OBS: obs(q_next),
                REWARD: torch.full((2, 2, 1), reward),
                TERMINATED: torch.full((2, 2, 1), terminated),
            },
        },
        batch_size=[2],
    )


def test_the_margin_term_counts_labelled_live_rows_only():
    loss = make_loss(margin_weight=1.0, n_step=1)
    q = [[[1.0, 2.0, 0.5], [1.0, 2.0, 0.5]], [[1.0, 1.5, 1.4], [3.0, 0.0, 0.0]]]
    zeros = [[[0.0] * 3] * 2] * 2
    mask = [[True, True], [True, False]]  # robot 1 of frame 1 is padding (finished)
    labelled = [[True, False], [True, True]]  # robot 1 of frame 0 is unlabelled
    batch = frames(q, zeros, expert=[[1, 0], [1, 1]], mask=mask, labelled=labelled)
    out = loss(batch)
    # Counted: (0, 0) with 0.0 and (1, 0) with 0.7; (0, 1) is unlabelled, (1, 1) padding.
    assert out["loss_margin"].item() == pytest.approx(0.35)
    # Changing what the uncounted rows' labels say changes nothing.
    batch[EXPERT] = torch.tensor([[1, 2], [1, 2]])
    assert loss(batch)["loss_margin"].item() == pytest.approx(0.35)
    # When every counted row's expert action leads by the margin, the term is zero.
    batch[EXPERT] = torch.tensor([[1, 2], [2, 2]])
    batch[OBS][1, 0, 0, 0, :3] = torch.tensor([0.0, 0.0, 1.0])
    assert loss(batch)["loss_margin"].item() == pytest.approx(0.0)


def test_td_terms_mask_padding_and_stop_at_termination():
    loss = make_loss(margin_weight=0.0, n_step=1, loss_function="l2")
    q_now = [[[1.0, 0, 0], [5.0, 0, 0]], [[2.0, 0, 0], [-7.0, 0, 0]]]
    q_next = [[[4.0, 0, 0]] * 2] * 2  # target network = online at the start: V(s') = 4
    mask = [[True, False], [True, True]]
    batch = frames(q_now, q_next, [[0, 0]] * 2, mask, [[False, False]] * 2, reward=1.0)
    # Targets 1 + 0.5 * 4 = 3; errors 2, -, 1, 10 (action 0 chosen); l2 = 0.5 * err^2? no: err^2.
    expected = (2.0**2 + 1.0**2 + 10.0**2) / 3
    assert loss(batch)["loss_td"].item() == pytest.approx(expected)
    batch["next", *TERMINATED] = torch.ones(2, 2, 1, dtype=torch.bool)  # arrivals: target 1
    expected = (0.0**2 + 1.0**2 + 8.0**2) / 3
    assert loss(batch)["loss_td"].item() == pytest.approx(expected)
    td_error = loss(batch)["td_error"]
    assert frame_priorities(td_error, batch[MASK]).tolist() == pytest.approx([0.0, 8.0])


def test_n_step_frames_stop_at_arrival_and_bootstrap_at_truncation():
    """Against a direct count on the 1-step rollout: per robot, sum gamma^j r over the next n
    steps of its world, stopping at its own arrival (terminated) or the world's end (then the
    truncated robot bootstraps after the steps taken)."""
    from mrpp_bench.envs.torchrl_env import BatchedGridEnv

    gamma, n = 0.5, 3
    env = BatchedGridEnv(
        "mrpp/Random-16x16-4r-v0",
        num_worlds=3,
        seed=1,
        expert="cost_to_go",
        height=6,
        width=6,
        num_robots=2,
        density=0.0,
        max_steps=7,
    )
    generator = torch.Generator().manual_seed(3)
    td = env.reset()
    steps = []
    for _ in range(40):
        # Mostly the teacher (arrivals), sometimes random (truncations).
        random = torch.randint(0, 5, td[MASK].shape, generator=generator)
        use = torch.rand(td[MASK].shape, generator=generator) < 0.3
        td[ACTION] = torch.where(use, random, td[EXPERT])
        step, td = env.step_and_maybe_reset(td)
        steps.append(step.clone())
    rollout = torch.stack(steps, dim=1)  # [W, T]
    nstep = NStepFrames(n, gamma)
    outputs = [nstep(rollout[:, t : t + 5]) for t in range(0, 40, 5)]
    out = torch.cat([o for o in outputs if o is not None], dim=1)
    assert out.shape[1] == 40 - n
    reward = rollout["next", *REWARD][..., 0]
    own_end = rollout["next", *TERMINATED][..., 0] & rollout[MASK]
    world_end = rollout["next", "done"][..., 0]
    arrivals = truncations = 0
    for w in range(3):
        for t in range(40 - n):
            for k in range(2):
                if not rollout[MASK][w, t, k]:
                    continue
                total, j = 0.0, 0
                while True:
                    total += gamma**j * float(reward[w, t + j, k])
                    if own_end[w, t + j, k] or world_end[w, t + j] or j == n - 1:
                        break
                    j += 1
                assert out["next", *REWARD][w, t, k, 0].item() == pytest.approx(total)
                stopped = bool(own_end[w, t + j, k])
                assert bool(out["next", *TERMINATED][w, t, k, 0]) == stopped
                if not stopped:  # bootstraps, gamma^(j + 1), from the observation j + 1 on
                    assert out[STEPS][w, t, k, 0].item() == j + 1
                    assert torch.equal(
                        out["next", *OBS][w, t, k], rollout["next", *OBS][w, t + j, k]
                    )
                arrivals += stopped and j > 0
                truncations += (not stopped) and bool(world_end[w, t + j]) and j < n - 1
                # The 1-step part is the plain transition.
                assert out[ONE_STEP, *REWARD][w, t, k, 0] == reward[w, t, k]
    assert arrivals > 5 and truncations > 5


def test_n_step_frames_from_a_collector_that_reuses_its_batch_equal_those_of_copies():
    """Collectors with ``return_same_td=True`` overwrite their batch in place: the frames the
    transform holds back for the next call must not change with it."""
    from torchrl.collectors import Collector

    from mrpp_bench.envs.torchrl_env import BatchedGridEnv

    def collect(same_td: bool) -> list:
        env = BatchedGridEnv("mrpp/PaperStatic-v0", num_worlds=2, seed=0, max_steps=12)
        torch.manual_seed(0)
        collector = Collector(
            env,
            None,  # random actions from the spec (torch's global generator)
            frames_per_batch=8,
            total_frames=48,
            auto_register_policy_transforms=False,
            return_same_td=same_td,
        )
        nstep = NStepFrames(3, 0.5)
        out = [nstep(batch if same_td else batch.clone()) for batch in collector]
        collector.shutdown()
        return [o for o in out if o is not None]

    reused, copied = collect(True), collect(False)
    assert len(reused) == len(copied) > 3
    for a, b in zip(reused, copied, strict=True):
        assert torch.equal(a["next", *REWARD], b["next", *REWARD])
        assert torch.equal(a["next", *OBS], b["next", *OBS])
        assert torch.equal(a[OBS], b[OBS])


def test_n_step_targets_in_the_loss_use_gamma_to_the_steps_taken():
    loss = make_loss(margin_weight=0.0, n_step=3, nstep_weight=1.0, loss_function="l2")
    zeros = [[[0.0] * 3] * 2] * 2
    batch = frames(zeros, [[[4.0, 0, 0]] * 2] * 2, [[0, 0]] * 2, [[True, True]] * 2, [[0, 0]] * 2)
    batch["next", *REWARD] = torch.full((2, 2, 1), 1.0)
    batch[STEPS] = torch.tensor([[2, 2], [3, 3]]).reshape(2, 2, 1)
    batch[ONE_STEP] = batch["next"].select(OBS, REWARD, TERMINATED).clone()
    # n-step targets 1 + 0.25 * 4 = 2 (frame 0) and 1 + 0.125 * 4 = 1.5 (frame 1).
    assert loss(batch)["loss_nstep"].item() == pytest.approx((2 * 2.0**2 + 2 * 1.5**2) / 4)


def test_the_sampler_draws_in_proportion_to_priority_and_weights_by_importance():
    torch.manual_seed(0)
    buffer = make_replay_buffer(8, None, [OBS], (1, 1, 1), prioritized=(1.0, 1.0))
    buffer.extend(TensorDict({OBS: torch.zeros(4, 1, 1, 1, 1, dtype=torch.uint8)}, [4]))
    buffer.update_priority(torch.arange(4), torch.tensor([1.0, 1.0, 2.0, 4.0]))
    sample = buffer.sample(20_000)
    share = torch.bincount(sample["index"], minlength=4).float() / 20_000
    assert share.tolist() == pytest.approx([0.125, 0.125, 0.25, 0.5], abs=0.01)
    weight = {
        int(i): float(w) for i, w in zip(sample["index"], sample["priority_weight"], strict=True)
    }
    # (N P)^-1 over the largest (the least likely frame's): 1, 1, 1/2, 1/4.
    assert [weight[i] for i in range(4)] == pytest.approx([1.0, 1.0, 0.5, 0.25], rel=1e-4)
    # A new frame gets the largest priority so far.
    buffer.extend(TensorDict({OBS: torch.zeros(1, 1, 1, 1, 1, dtype=torch.uint8)}, [1]))
    sampler: ProportionalSampler = buffer._sampler
    assert sampler._p[4].item() == pytest.approx(sampler._p[3].item())


def demo_config(**train):
    config = load_train_config(TINY)
    return dataclasses.replace(
        config,
        env={**config.env, "num_robots": 2},
        train=dataclasses.replace(
            config.train,
            **{
                "expert": "cost_to_go",
                "demo_frames": 320,
                "pretrain_updates": 20,
                "demo_share": 0.25,
                "relabel": True,
                "margin_weight": 1.0,
                "n_step": 3,
                "prioritized": True,
                "total_frames": 640,
                "eval_every": 320,
                "eval_episodes": 2,
                **train,
            },
        ),
    )


def test_priorities_are_updated_from_the_td_errors_of_the_sampled_rows(tmp_path, monkeypatch):
    from mrpp_bench.agents.dqn import train

    seen, updated = [], []
    forward = DQfDLoss.forward

    def spy_loss(self, tensordict):
        out = forward(self, tensordict)
        seen.append((out["td_error"].clone(), tensordict[MASK].clone(), tensordict.shape[0]))
        return out

    update = ProportionalSampler.update_priority

    def spy_update(self, index, priority, *, storage=None):
        updated.append((torch.as_tensor(index).clone(), torch.as_tensor(priority).clone()))
        return update(self, index, priority, storage=storage)

    monkeypatch.setattr(DQfDLoss, "forward", spy_loss)
    monkeypatch.setattr(ProportionalSampler, "update_priority", spy_update)
    result = train(demo_config(), tmp_path)
    # Pre-training updates draw on the demonstrations alone: no agent priorities.
    assert len(seen) == result.updates == 20 + len(updated)
    agent_rows = 32 - round(32 * 0.25)
    for (td_error, mask, rows), (index, priority) in zip(seen[20:], updated, strict=True):
        assert rows == 32 and index.shape == (agent_rows,)
        expected = frame_priorities(td_error[:agent_rows], mask[:agent_rows])
        assert torch.equal(priority, expected)
        assert (priority > 0).any()


def test_a_demo_run_resumes_exactly(tmp_path):
    from mrpp_bench.agents.checkpoint import load_checkpoint
    from mrpp_bench.agents.dqn import CHECKPOINT_FILE, train

    config = demo_config()
    whole, part = tmp_path / "whole", tmp_path / "part"
    train(config, whole)
    train(config.replace_train(total_frames=320), part)
    train(config, part, resume=True)
    a = load_checkpoint(whole / CHECKPOINT_FILE).state_dict
    b = load_checkpoint(part / CHECKPOINT_FILE).state_dict
    for key in a:
        assert torch.equal(a[key], b[key]), key


@pytest.mark.parametrize(
    ("train", "message"),
    [
        ({"relabel": True, "margin_weight": 1.0}, "relabel, margin_weight need"),
        ({"margin_weight": 1.0}, "margin_weight need"),
        ({"expert": "cost_to_go", "pretrain_updates": 10}, "set demo_frames > 0"),
        ({"expert": "cost_to_go", "backend": "pettingzoo"}, 'use backend = "batched"'),
        ({"n_step": 0}, "n_step must be >= 1"),
        ({"n_step": 2, "skip_padding": True}, "skip_padding works with the plain"),
        ({"priority_alpha": 1.5}, r"priority_alpha must be in \[0, 1\]"),
        ({"expert": "astar"}, "expert='astar' is not valid"),
        ({"expert": "cost_to_go", "demo_frames": 100, "demo_share": 0.5}, "multiple of"),
        ({"n_step": 4}, r"n_step=4 must be below the steps per world of a batch"),
        ({"demo_share": 1.0}, r"demo_share must be in \[0, 1\)"),
        ({"expert": "cost_to_go", "relabel": True}, "margin_weight = 0 switches off"),
        ({"expert": "cost_to_go", "demo_frames": 64}, "never learned from"),
        (
            {"recipe": "demo", "total_frames": 900 * 64, "eval_every": 64},
            "would reach the demonstrations",
        ),
    ],
)
def test_bad_demo_settings_name_the_field_and_the_fix(train, message):
    with pytest.raises(TrainConfigError, match=message):
        build_config({"train": train}, "test")


def test_the_demo_recipe_sets_the_dqfd_fields():
    config = build_config({"train": {"recipe": "demo"}}, "test").train
    assert (config.expert, config.relabel) == ("cost_to_go", True)
    assert config.demo_frames > 0 and config.margin_weight > 0
    assert dqfd.GROUP == "robot"
