"""A sweep's grid and seeds, read and checked without torch (standard library only).

``--seeds`` (ranges and lists) and ``--grid KEY=V1,V2,...`` (each key an option of the swept
command) are read here, and every combination of the grid's values is parsed as the command
would parse it, with its own parser (built from its light options module) and its configs'
own checks (:func:`tactile_rl.trainers.config_cli.check_configs`). So a grid key that is not
an option, a value of the wrong type or out of its config's range is refused when the
command line is parsed, before anything loads; :mod:`tactile_rl.trainers.sweep` runs the
cells.
"""

from __future__ import annotations

import argparse
import importlib
import itertools
import re
from collections.abc import Sequence
from typing import Any

from tactile_rl.trainers.cli_parser import CommandParser
from tactile_rl.trainers.config_cli import check_configs, parse_bool

RESERVED = ("seed", "run_dir", "resume", "quiet", "help")
"""Options the sweep sets itself for every cell."""
OPTIONS = {"explore": "tactile_rl.trainers.options.explore",
           "exploit": "tactile_rl.trainers.options.exploit"}
"""The commands a sweep runs -> their options modules (``add_arguments``, light)."""


class GridError(ValueError):
    """A ``--grid`` or ``--seeds`` value that cannot be used (the message names it)."""


def parse_seeds(text: str) -> list[int]:
    """``--seeds``: ranges and lists, e.g. ``0-19``, ``0,3,7`` or ``0-4,10-12``."""
    seeds: list[int] = []
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise GridError(f"--seeds {text}: {part.strip()!r} is not a seed or a range "
                            f"FIRST-LAST (e.g. 0-19 or 0,3,7)")
        first = int(match.group(1))
        last = int(match.group(2)) if match.group(2) is not None else first
        if last < first:
            raise GridError(f"--seeds {text}: the range {part.strip()} runs backwards")
        seeds += range(first, last + 1)
    duplicates = sorted({s for s in seeds if seeds.count(s) > 1})
    if duplicates:
        raise GridError(f"--seeds {text}: seed {duplicates[0]} is given twice")
    return seeds


def seeds_option(text: str) -> str:
    """``--seeds``'s argparse type: the text, once :func:`parse_seeds` reads it."""
    try:
        parse_seeds(text)
    except GridError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("--seeds ")) from None
    return text


def command_parser(command: str) -> CommandParser:
    """The swept command's own parser, raising :class:`GridError` instead of exiting."""
    module = importlib.import_module(OPTIONS[command])

    class Parser(CommandParser):
        def error(self, message: str) -> Any:
            raise GridError(message)

    parser = Parser(prog=f"tactile-rl {command}")
    module.add_arguments(parser)
    return parser


def parse_grid(items: Sequence[str], parser: CommandParser, command: str
               ) -> list[tuple[str, list[str]]]:
    """``--grid KEY=V1,V2,...`` items -> ``[(key, values)]``, each key an option of the
    command (``parser``'s)."""
    grid: list[tuple[str, list[str]]] = []
    for item in items:
        key, equals, text = item.partition("=")
        key = key.strip().lstrip("-").replace("-", "_")
        values = [v.strip() for v in text.split(",")]
        if not equals or not key or not all(values):
            raise GridError(f"--grid {item}: expected KEY=V1,V2,... (e.g. inskills=4,7,10)")
        if key in RESERVED:
            raise GridError(f"--grid {item}: the sweep sets --{key.replace('_', '-')} itself"
                            + (" (use --seeds)" if key == "seed" else ""))
        if parser.option(key) is None:
            raise GridError(f"--grid {item}: tactile-rl {command} has no option "
                            f"--{key.replace('_', '-')}")
        if any(key == k for k, _ in grid):
            raise GridError(f"--grid {item}: {key} is given twice")
        if len(set(values)) < len(values):
            raise GridError(f"--grid {item}: a value is given twice")
        grid.append((key, values))
    return grid


def option_words(parser: CommandParser, key: str, value: str) -> list[str]:
    """The command-line words that set option ``key`` to ``value``."""
    action = parser.option(key)
    assert action is not None
    flag = action.option_strings[-1]
    if action.nargs == 0:  # a flag (store_true)
        try:
            return [flag] if parse_bool(value) else []
        except argparse.ArgumentTypeError:
            raise GridError(f"--grid {key}={value}: {flag} is a flag: give true or "
                            f"false") from None
    if action.nargs in ("+", "*"):
        return [flag, *value.split()]
    return [flag, value]


def combinations(grid: list[tuple[str, list[str]]], parser: CommandParser
                 ) -> list[tuple[tuple[tuple[str, str], ...], list[str]]]:
    """Every combination of the grid's values, with the words that set them, each parsed as
    the command parses it and checked by its configs (a refusal names the combination)."""
    found = []
    for combination in itertools.product(*(values for _, values in grid)):
        values = tuple(zip((key for key, _ in grid), combination, strict=True))
        try:
            words = [w for key, value in values for w in option_words(parser, key, value)]
            check_configs(parser.parse_args([*words, "--seed", "0"]))
        except ValueError as error:
            shown = " ".join(f"{k}={v}" for k, v in values)
            raise GridError(f"--grid {shown}: {error}") from None
        found.append((values, words))
    return found


def check_sweep_arguments(args: argparse.Namespace) -> None:
    """The sweep's grid, read and checked before anything loads (:class:`GridError`)."""
    parser = command_parser(args.sweep_command)
    combinations(parse_grid(args.grid, parser, args.sweep_command), parser)
