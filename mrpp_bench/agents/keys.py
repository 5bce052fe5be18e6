"""The TensorDict keys of the DQN's frames, one place for the loop, the losses and the tests.

The group is ``BatchedGridEnv``'s (and ``PettingZooWrapper``'s default group map): ``"robot"``.
"""

from __future__ import annotations

from mrpp_bench.envs.torchrl_env import GROUP

OBS = (GROUP, "observation")
ACTION = (GROUP, "action")
MASK = (GROUP, "mask")
ACTION_VALUE = (GROUP, "action_value")
CHOSEN = (GROUP, "chosen_action_value")
REWARD = (GROUP, "reward")
DONE = (GROUP, "done")
TERMINATED = (GROUP, "terminated")
TRUNCATED = (GROUP, "truncated")
#: The teacher's action in the frame's state (``BatchedGridEnv(expert=...)``).
EXPERT = (GROUP, "expert_action")
#: Whether the margin term counts a frame's robot rows (demonstrations; relabelled frames).
LABELLED = (GROUP, "labelled")
#: The per-robot steps of an n-step target (its discount is ``gamma ** steps``).
STEPS = (GROUP, "steps_to_next_obs")
