"""The compiled kernels stay readable: arrays that travel together go as one tuple, so no
kernel takes more than 12 parameters (issue 24)."""

from __future__ import annotations

import ast
from pathlib import Path

import tactile_rl.kernels

KERNELS = Path(tactile_rl.kernels.__file__).parent
LIMIT = 12


def parameter_counts() -> dict[str, int]:
    counts = {}
    for path in sorted(KERNELS.glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef):
                arguments = node.args
                counts[f"{path.name}:{node.name}"] = len(
                    [*arguments.posonlyargs, *arguments.args, *arguments.kwonlyargs])
    return counts


def test_no_kernel_takes_more_than_twelve_parameters():
    counts = parameter_counts()
    assert "call_stack.py:observe" in counts and "tabular_episode.py:run_episode" in counts
    assert {name: n for name, n in counts.items() if n > LIMIT} == {}
