"""The Python API tour (docs/python-api.md) runs as written, and does what its comments say."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
import torch

PAGE = Path(__file__).resolve().parents[1] / "docs" / "python-api.md"


@pytest.mark.slow
def test_the_python_tour_runs() -> None:
    pytest.importorskip("gymnasium", reason="the [gym] extra is not installed")
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.DOTALL)
    assert len(blocks) == 2, f"{PAGE.name} should hold two Python blocks, not {len(blocks)}"
    names: dict[str, Any] = {}
    exec(compile(blocks[0], str(PAGE), "exec"), names)
    # 20 chain states, 2 primitives; the curious agent's modules: 4 inSkills, explorer, progressor
    assert names["q"].shape == (20, 2)
    agents = names["agents"]
    assert agents.q.shape[:1] == (100,) and agents.q.shape[2] == 20
    assert torch.isfinite(agents.q).all()
    assert names["lake"].n_states == 16


def test_the_run_loop_example_runs(capsys) -> None:
    pytest.importorskip("gymnasium", reason="the [gym] extra is not installed")
    block = re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.DOTALL)[1]
    names: dict[str, Any] = {}
    exec(compile(block, str(PAGE), "exec"), names)
    lines = capsys.readouterr().out.split("\n")
    printed = [line.split() for line in lines if line.strip()]
    assert [int(episode) for episode, _ in printed] == [1, 2, 3, 4, 5]
    covered = [int(count) for _, count in printed]
    assert covered == sorted(covered) and 1 <= covered[-1] <= 16
    assert int(names["agent"].episode) == 5
