"""Command-line options generated from frozen config dataclasses.

Every field of a config becomes ``--field-name`` (underscores as dashes), typed from its
default, with the field's docstring as help when available; the dataclass validates the
values and names a bad field in its ``ValueError``. :func:`check_configs` makes each config
given on the command line from its options once the line has parsed, so that a value out of
its config's range is refused then, by the config's own check, before anything loads.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import itertools
import sys
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
CONFIGS: dict[str, type] = {}
"""The config classes whose options were added (:func:`add_config_arguments`), by name (the
prefix of their options' ``dest``)."""


@functools.cache
def _module_tree(path: str) -> ast.Module:
    return ast.parse(Path(path).read_text(encoding="utf-8"))


def _field_docs(cls: type) -> dict[str, str]:
    """The string literal under each field in the class body (its docstring), read from the
    source of the class's module (parsed once per module)."""
    path = getattr(sys.modules.get(cls.__module__), "__file__", None)
    try:
        tree = _module_tree(path) if path else None
    except (OSError, SyntaxError):
        tree = None
    body = next((node.body for node in (tree.body if tree else [])
                 if isinstance(node, ast.ClassDef) and node.name == cls.__name__), [])
    docs: dict[str, str] = {}
    for node, following in itertools.pairwise(body):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)):
            docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def add_config_arguments(parser: argparse.ArgumentParser | Any, cls: type, *,
                         skip: tuple[str, ...] = (), title: str | None = None) -> None:
    """Add one option per scalar field of ``cls`` (nested dataclasses are skipped)."""
    group = parser.add_argument_group(title or cls.__name__)
    CONFIGS[cls.__name__] = cls
    docs = _field_docs(cls)
    defaults = cls()
    for field in dataclasses.fields(cls):
        if field.name in skip:
            continue
        default = getattr(defaults, field.name)
        flag = "--" + field.name.replace("_", "-")
        help_text = docs.get(field.name, "") + f" (default: {default!r})"
        if dataclasses.is_dataclass(default):
            continue
        if isinstance(default, bool):
            group.add_argument(flag, type=parse_bool, default=None, metavar="BOOL",
                               help=help_text, dest=f"{cls.__name__}.{field.name}")
        elif isinstance(default, tuple):
            group.add_argument(flag, type=int, nargs="+", default=None, help=help_text,
                               dest=f"{cls.__name__}.{field.name}", metavar="N")
        else:
            group.add_argument(flag, type=type(default), default=None, help=help_text,
                               dest=f"{cls.__name__}.{field.name}",
                               metavar=field.name.upper())


def overrides_from_args(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields of ``cls`` given on the command line."""
    prefix = cls.__name__ + "."
    values = {}
    for key, value in vars(args).items():
        if key.startswith(prefix) and value is not None:
            name = key[len(prefix):]
            values[name] = tuple(value) if isinstance(value, list) else value
    return values


def check_configs(args: argparse.Namespace) -> None:
    """Make every config some of whose options were given, from those options and its
    defaults: its own checks refuse a bad value now. The ``ValueError`` names the option as
    typed and its value, e.g. ``--progress bogus: progress must be one of ...``. (A command
    may set other defaults, e.g. the finger column of Table 1; the configs check each
    field's own range, which does not depend on them.)"""
    names = {key.partition(".")[0] for key in vars(args) if "." in key}
    for name in sorted(names & set(CONFIGS)):
        cls = CONFIGS[name]
        given = overrides_from_args(args, cls)
        if not given:
            continue
        try:
            cls(**given)
        except (ValueError, TypeError) as error:
            message = str(error)
            field = message.split(" ", 1)[0]
            if field in given:
                value = given[field]
                shown = " ".join(map(str, value)) if isinstance(value, tuple) else value
                raise ValueError(f"--{field.replace('_', '-')} {shown}: {message}") from None
            flags = ", ".join(f"--{f.replace('_', '-')}" for f in given)
            raise ValueError(f"{flags}: {message}") from None


def parse_bool(text: str) -> bool:
    """An option's true or false (1/0, yes/no, on/off too)."""
    lowered = text.lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def config_to_dict(config: Any) -> dict[str, Any]:
    """``asdict`` with tuples kept as lists (JSON-friendly)."""
    return dataclasses.asdict(config)
