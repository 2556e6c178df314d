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
    assert len(blocks) == 1, f"{PAGE.name} should hold one Python block, not {len(blocks)}"
    names: dict[str, Any] = {}
    exec(compile(blocks[0], str(PAGE), "exec"), names)
    # 20 chain states, 2 primitives; the curious agent's modules: 4 inSkills, explorer, progressor
    assert names["q"].shape == (20, 2)
    agents = names["agents"]
    assert agents.q.shape[:1] == (100,) and agents.q.shape[2] == 20
    assert torch.isfinite(agents.q).all()
    assert names["lake"].n_states == 16
