"""Learned agents: a TorchRL DQN whose Q network is shared by the robots (or one per robot).

Needs the ``learn`` extra (torch, torchrl, tensordict): ``pip install "mrpp-bench[learn]"``.
"""

from __future__ import annotations
