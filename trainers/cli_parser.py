"""The command line's parser: argparse, with errors in one line that name the subcommand, and
an explicit record of its options.

argparse prints a command's whole usage before an error (36 lines for ``explore``), and an
option unknown to a subcommand is reported by the top-level parser (``tactile-rl: error:
unrecognized arguments``). :class:`CommandParser` says instead, on one line of stderr,
``tactile-rl explore: error: <what was wrong> (see tactile-rl explore --help)``; the exit
status stays argparse's 2. Subparsers made by ``add_subparsers`` are of the same class.

argparse keeps no public list of a parser's options, and the sweep (which checks a grid's
keys) and the resume command line (which repeats the options given) need one: every option
added to a :class:`CommandParser`, directly or through its argument groups, is kept in
:attr:`CommandParser.options`, and the parsers of its subcommands in
:attr:`CommandParser.subcommands`.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any, NoReturn


class RecordingGroup:
    """An argument group (or mutually exclusive group) that records each option it adds in
    its parser's :attr:`CommandParser.options`; otherwise the group itself."""

    def __init__(self, group: Any, options: list[argparse.Action]) -> None:
        self._group = group
        self._options = options

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        action = self._group.add_argument(*args, **kwargs)
        self._options.append(action)
        return action

    def add_argument_group(self, *args: Any, **kwargs: Any) -> RecordingGroup:
        return RecordingGroup(self._group.add_argument_group(*args, **kwargs), self._options)

    def add_mutually_exclusive_group(self, **kwargs: Any) -> RecordingGroup:
        return RecordingGroup(self._group.add_mutually_exclusive_group(**kwargs),
                              self._options)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._group, name)


class CommandParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line naming the (sub)command, and which
    records its options (:attr:`options`) and subcommands (:attr:`subcommands`)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.options: list[argparse.Action] = []
        """Every option and positional added, in order (``-h`` first, unless no help)."""
        self.subcommands: dict[str, CommandParser] = {}
        """The parsers of the subcommands (``add_subparsers``), by name."""
        super().__init__(*args, **kwargs)

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        action = super().add_argument(*args, **kwargs)
        self.options.append(action)
        return action

    def add_argument_group(self, *args: Any, **kwargs: Any) -> Any:
        return RecordingGroup(super().add_argument_group(*args, **kwargs), self.options)

    def add_mutually_exclusive_group(self, **kwargs: Any) -> Any:
        return RecordingGroup(super().add_mutually_exclusive_group(**kwargs), self.options)

    def add_subparsers(self, **kwargs: Any) -> Any:
        action = super().add_subparsers(**kwargs)
        self.subcommands = action.choices  # name -> parser, filled by action.add_parser
        return action

    def option(self, key: str) -> argparse.Action | None:
        """The option ``--key`` (``_`` and ``-`` alike), or None."""
        flag = "--" + key.lstrip("-").replace("_", "-")
        return next((a for a in self.options if flag in a.option_strings), None)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                   namespace: argparse.Namespace | None = None) -> argparse.Namespace:
        words = list(args) if args is not None else None
        parsed, unknown = self.parse_known_args(words, namespace)
        if unknown:
            self.command_of(words or []).error(f"unrecognized arguments: {' '.join(unknown)}")
        return parsed

    def command_of(self, words: Sequence[str]) -> CommandParser:
        """The deepest (sub)parser that ``words`` name."""
        node = self
        for word in words:
            if word in node.subcommands:
                node = node.subcommands[word]
        return node
