from __future__ import annotations

from pathlib import Path

import pytest

from mrpp_bench.agents.config import load_train_config
from mrpp_bench.agents.dqn import train

TINY = Path(__file__).resolve().parents[2] / "experiments" / "train" / "tiny.toml"


@pytest.fixture(scope="session")
def trained(tmp_path_factory):
    """The tiny config trained once for the whole test session (about 20 s)."""
    out = tmp_path_factory.mktemp("tiny")
    config = load_train_config(TINY)
    result = train(config, out)
    return config, out, result
