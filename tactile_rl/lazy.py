"""Lazy package imports (PEP 562): a package's names are imported when first used.

So ``import tactile_rl.agent.config`` (the configuration, standard library only) does not run
the torch-importing modules of ``tactile_rl.agent``, while ``from tactile_rl.agent import
CuriousAgent`` works as before. The package writes its imports once, under ``if
TYPE_CHECKING:`` (where type checkers and readers see them), and hands its module to
:func:`lazy_imports`::

    if TYPE_CHECKING:
        from tactile_rl.agent.agent import CuriousAgent

    __getattr__, __dir__ = lazy_imports(__name__, __file__)
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def type_checking_imports(source: str) -> dict[str, str]:
    """name -> module of every ``from module import name`` under ``if TYPE_CHECKING:``."""
    found: dict[str, str] = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for statement in node.body:
                if isinstance(statement, ast.ImportFrom) and statement.module:
                    found.update({alias.asname or alias.name: statement.module
                                  for alias in statement.names})
    return found


def lazy_imports(package: str, path: str
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of the package ``package`` (its ``__init__.py`` at
    ``path``), serving the names its ``TYPE_CHECKING`` block imports."""
    home = type_checking_imports(Path(path).read_text(encoding="utf-8"))

    def attribute(name: str) -> Any:
        module = home.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)  # imported once
        return value

    def names() -> list[str]:
        return sorted({*vars(sys.modules[package]), *home})

    return attribute, names
