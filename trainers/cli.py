"""The ``tactile-rl`` command line.

Each subcommand has an options module with its ``add_arguments(parser)`` and a command module
with its ``run(args) -> int``; this file only lists them, so ``tactile-rl --help`` shows exactly
the subcommands that exist. The options modules import light modules only (the frozen config
dataclasses and the standard library: :mod:`tactile_rl.trainers.options`), so the parser is
built without torch, and ``--help`` and argument errors answer at once (:func:`main` builds
the options of the subcommand named only). The command module of that subcommand (with torch,
TorchRL, the finger's physics) is imported only once the command line has parsed.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Collection, Sequence
from dataclasses import dataclass

from tactile_rl.trainers.cli_parser import CommandParser


@dataclass(frozen=True)
class Subcommand:
    """Where a subcommand's options and its run are, and its one-line help."""

    options: str
    """The module with ``add_arguments(parser)`` (light: no torch)."""
    command: str
    """The module with ``run(args) -> int``."""
    help: str


SUBCOMMANDS: dict[str, Subcommand] = {
    "demo": Subcommand(
        "tactile_rl.trainers.options.demo", "tactile_rl.trainers.demo",
        "the main job: curious exploration of the simulated finger, Figs. 9-10 and the "
        "surface-classification task (--chain-walk: Figs. 3-4)"),
    "explore": Subcommand(
        "tactile_rl.trainers.options.explore", "tactile_rl.trainers.explore",
        "curious exploration of the chain walk or the simulated finger (--resume)"),
    "exploit": Subcommand(
        "tactile_rl.trainers.options.exploit", "tactile_rl.trainers.exploit",
        "learn an external task with saved skills, or from scratch (--resume)"),
    "sweep": Subcommand(
        "tactile_rl.trainers.options.sweep", "tactile_rl.trainers.sweep",
        "a grid of explore or exploit options times seeds, one run folder each, with a "
        "summary table and plot (resumes; --ray)"),
    "emulate": Subcommand(
        "tactile_rl.trainers.options.emulate", "tactile_rl.trainers.emulate",
        "serve the simulated finger over the real finger's serial and UDP protocols, with "
        "fault injection"),
    "calibrate": Subcommand(
        "tactile_rl.trainers.options.calibrate", "tactile_rl.trainers.calibrate",
        "measure the finger's encoder calibration by driving both motors to their limits"),
    "reproduce": Subcommand(
        "tactile_rl.trainers.reproduce", "tactile_rl.trainers.reproduce",
        "regenerate one of the paper's figures (PNG + JSON)"),
    "cluster": Subcommand(
        "tactile_rl.trainers.cluster", "tactile_rl.trainers.cluster",
        "cluster a folder of recordings offline with the agent's spectrum and abstractor "
        "(purity, ARI, confusion, mean spectra)"),
}
"""name -> its options, its command and its one-line help."""


def build_parser(commands: Collection[str] | None = None) -> CommandParser:
    """The parser, with the options of every subcommand, or only of those in ``commands``
    (the others are listed without their options). Only light options modules are
    imported either way."""
    parser = CommandParser(
        prog="tactile-rl",
        description="Curiosity-driven learning of tactile skills (Pape et al., 2012).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, subcommand in SUBCOMMANDS.items():
        command = sub.add_parser(name, help=subcommand.help, description=subcommand.help)
        if commands is None or name in commands:
            importlib.import_module(subcommand.options).add_arguments(command)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the parsed command line: the subcommand's ``run(args)``."""
    return int(importlib.import_module(SUBCOMMANDS[args.command].command).run(args))


def quiet_libraries() -> None:
    """Keep TorchRL's INFO lines (with colour codes) off the user's stdout: warnings and
    errors only, on stderr (unless the user's environment sets them otherwise). TorchRL reads
    the environment when it is imported; if it already is, its logger is set to WARNING."""
    os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")
    os.environ.setdefault("TORCHRL_CONSOLE_STREAM", "stderr")
    if "torchrl" in sys.modules and os.environ["RL_LOGGING_LEVEL"] == "WARNING":
        logging.getLogger("torchrl").setLevel(logging.WARNING)  # imported before this ran


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    quiet_libraries()
    named = [word for word in argv if not word.startswith("-")][:1]  # the subcommand
    args = build_parser(named).parse_args(argv)  # --help and argument errors exit here
    try:
        return run(args)
    except (ValueError, FileNotFoundError, FileExistsError) as error:  # say what was wrong
        print(f"tactile-rl {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tactile-rl {args.command}: interrupted (Ctrl-C)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
