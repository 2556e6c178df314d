"""The ``tactile-rl`` command line.

Each subcommand has an options module with its ``add_arguments(parser)`` and a command module
with its ``run(args) -> int``; this file only lists them, so ``tactile-rl --help`` shows exactly
the subcommands that exist. The options modules import light modules only (the frozen config
dataclasses and the standard library: :mod:`tactile_rl.trainers.options`), so the parser is
built without torch, and ``--help`` and argument errors answer at once (:func:`main` builds
the options of the subcommand named only). The command module of that subcommand (with torch,
TorchRL, the finger's physics) is imported only once the command line has parsed, and checked:
:func:`check_arguments` makes the configs the options set (their own checks) and runs the
options module's ``check_arguments(args)`` if it has one (the checks that need several
values, e.g. a sweep's grid), so that a bad value is refused, in one line naming the option,
before anything loads.

Errors once a command runs are one line too: a ``ValueError`` (the project's refusals, a
:class:`~tactile_rl.trainers.checkpoint.CheckpointError`, an
:class:`~tactile_rl.trainers.options.output_folder.OutputFolderError`) exits 2, an
``OSError`` (a full disk, a folder made read-only mid-run) exits 1 naming the path, Ctrl-C
exits 130.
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
from tactile_rl.trainers.config_cli import check_configs

EXIT_USAGE, EXIT_FAILED, EXIT_INTERRUPTED = 2, 1, 130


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


def check_arguments(args: argparse.Namespace) -> None:
    """The checks after parsing, before anything loads: the configs the options set, then the
    options module's own ``check_arguments(args)`` (a ``ValueError`` names the option)."""
    check_configs(args)
    check = getattr(importlib.import_module(SUBCOMMANDS[args.command].options),
                    "check_arguments", None)
    if check is not None:
        check(args)


def os_error_line(error: OSError) -> str:
    """An ``OSError`` in one line with its path: ``cannot write figures/fig4.json: No space
    left on device``."""
    if error.filename is None:
        return str(error)
    what = error.strerror or type(error).__name__
    also = f" -> {error.filename2}" if error.filename2 is not None else ""
    return f"{error.filename}{also}: {what}"


def command_name(args: argparse.Namespace) -> str:
    """The command as typed: ``sweep``, ``reproduce fig4``."""
    return " ".join(str(w) for w in (args.command, getattr(args, "figure", None)) if w)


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
    parser = build_parser(named)
    args = parser.parse_args(argv)  # --help and argument errors exit here
    try:
        check_arguments(args)
    except ValueError as error:  # as the parser says it, but returned
        command = parser.command_of(argv)
        print(f"{command.prog}: error: {error} (see {command.prog} --help)", file=sys.stderr)
        return EXIT_USAGE
    try:
        return run(args)
    except (ValueError, FileNotFoundError, FileExistsError) as error:  # say what was wrong
        print(f"tactile-rl {command_name(args)}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:  # a full disk, a folder made read-only while it ran
        print(f"tactile-rl {command_name(args)}: error: {os_error_line(error)}",
              file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"tactile-rl {command_name(args)}: interrupted (Ctrl-C)", file=sys.stderr)
        return EXIT_INTERRUPTED

if __name__ == "__main__":
    sys.exit(main())
