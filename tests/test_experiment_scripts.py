"""Each figure's module also runs as a script (``python -m tactile_rl.trainers.experiments.NAME``):
its
``if __name__ == "__main__"`` block must come last, or the script calls functions the module
has not defined yet (``finger_skills`` once drew its PNG with a ``plot`` defined below it)."""

import ast
from pathlib import Path

import pytest

EXPERIMENTS = sorted((Path(__file__).resolve().parent.parent / "trainers" / "experiments")
                     .glob("*.py"))


def is_main_guard(node: ast.stmt) -> bool:
    return (isinstance(node, ast.If) and isinstance(node.test, ast.Compare)
            and isinstance(node.test.left, ast.Name) and node.test.left.id == "__name__")


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.stem)
def test_the_script_entry_point_comes_after_everything_it_calls(path: Path) -> None:
    body = ast.parse(path.read_text()).body
    guards = [i for i, node in enumerate(body) if is_main_guard(node)]
    assert guards in ([], [len(body) - 1]), f"{path.name}: the __main__ block is not last"
