"""The docs' own-env example runs as written: a gymnasium env in a module of the user's,
explored as ``--env gym:MODULE:ID`` (docs/gym-study.md, the README's tour)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from tactile_rl.agent import AgentConfig
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.run import read_metrics
from tactile_rl.trainers.run_config import RunConfig

PAGE = Path(__file__).resolve().parents[1] / "docs" / "gym-study.md"


def documented_module() -> str:
    """The page's `my_envs.py`, the Python block that starts with that file name."""
    found = re.search(r"```python\n(# my_envs\.py\n.*?)```", PAGE.read_text(), re.DOTALL)
    assert found, f"{PAGE.name} has no ```python block starting with '# my_envs.py'"
    return found.group(1)


def test_the_documented_env_of_ones_own_explores(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("gymnasium", reason="the [gym] extra is not installed")
    (tmp_path / "my_envs.py").write_text(documented_module())
    monkeypatch.syspath_prepend(str(tmp_path))  # what PYTHONPATH=. does on the page
    monkeypatch.delitem(sys.modules, "my_envs", raising=False)
    config = RunConfig(env="gym:my_envs:Ring-v0", episodes=3, agent=AgentConfig(k=4))
    agent = explore(config, tmp_path / "run", quiet=True)
    # the ring of the page: 12 cells, two moves
    assert agent.n_states == 12 and agent.layout.n_primitives == 2
    assert len(read_metrics(tmp_path / "run" / "metrics.csv")) == 3
