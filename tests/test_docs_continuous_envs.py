"""The continuous-observation page's Python example runs as written and draws its picture
(docs/continuous-envs.md)."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parents[1] / "docs" / "continuous-envs.md"


def test_the_pages_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("gymnasium", reason="the [gym] extra is not installed")
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.DOTALL)
    assert len(blocks) == 1, f"{PAGE.name} should have one Python example"
    (tmp_path / "example.py").write_text(blocks[0])
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(tmp_path / "example.py"), run_name="__main__")
    assert (tmp_path / "mountain-car.png").read_bytes()[:4] == b"\x89PNG"
    # (TorchRL's own INFO lines, e.g. a replay buffer's storage, are not the example's)
    lines = [line for line in capsys.readouterr().out.splitlines() if "[torchrl]" not in line]
    assert [line.split(":")[0] for line in lines] == ["I1", "I2", "I3"]
    assert all(re.search(r"reached its cluster in \d+% of 3 greedy rollouts", line)
               for line in lines)
