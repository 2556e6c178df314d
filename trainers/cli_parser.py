"""The command line's parser: argparse, with errors in one line that name the subcommand.

argparse prints a command's whole usage before an error (36 lines for ``explore``), and an
option unknown to a subcommand is reported by the top-level parser (``tactile-rl: error:
unrecognized arguments``). :class:`CommandParser` says instead, on one line of stderr,
``tactile-rl explore: error: <what was wrong> (see tactile-rl explore --help)``; the exit
status stays argparse's 2. Subparsers made by ``add_subparsers`` are of the same class.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import NoReturn


class CommandParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line naming the (sub)command."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                   namespace: argparse.Namespace | None = None) -> argparse.Namespace:
        words = list(args) if args is not None else None
        parsed, unknown = self.parse_known_args(words, namespace)
        if unknown:
            self._command_of(words or []).error(f"unrecognized arguments: {' '.join(unknown)}")
        return parsed

    def _command_of(self, words: list[str]) -> argparse.ArgumentParser:
        """The deepest (sub)parser that ``words`` name."""
        node: argparse.ArgumentParser = self
        for word in words:
            sub = next((action for action in node._actions
                        if isinstance(action, argparse._SubParsersAction)), None)
            if sub is None:
                break
            if word in sub.choices:
                node = sub.choices[word]
        return node
