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
