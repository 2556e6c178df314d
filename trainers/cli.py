"""The ``tactile-rl`` command line.

Each subcommand lives in its own module and registers an ``add_arguments(parser)`` and a
``run(args) -> int``; this file only lists them, so ``tactile-rl --help`` shows exactly the
subcommands that exist. Only the subcommand named on the command line is imported (its
modules pull in torch, TorchRL and the finger's physics), and its option table is cached
(:mod:`tactile_rl.trainers.cli_cache`), so ``--help`` and argument errors answer at once.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from tactile_rl.trainers import cli_cache
from tactile_rl.trainers.cli_parser import CommandParser

PACKAGE = "tactile_rl.trainers"

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": (f"{PACKAGE}.demo", "the main job: curious exploration of the simulated finger, "
             "Figs. 9-10 and the surface-classification task (--chain-walk: Figs. 3-4)"),
    "explore": (f"{PACKAGE}.explore",
                "curious exploration of the chain walk or the simulated finger (--resume)"),
    "exploit": (f"{PACKAGE}.exploit", "learn an external task with saved skills, or from scratch "
                "(--resume)"),
    "sweep": (f"{PACKAGE}.sweep", "a grid of explore or exploit options times seeds, one run "
              "folder each, with a summary table and plot (resumes; --ray)"),
    "emulate": (f"{PACKAGE}.emulate", "serve the simulated finger over the real finger's serial "
                "and UDP protocols, with fault injection"),
    "calibrate": (f"{PACKAGE}.calibrate", "measure the finger's encoder calibration by driving "
                  "both motors to their limits"),
    "reproduce": (f"{PACKAGE}.reproduce", "regenerate one of the paper's figures (PNG + JSON)"),
    "cluster": (f"{PACKAGE}.cluster", "cluster a folder of recordings offline with the agent's "
                "spectrum and abstractor (purity, ARI, confusion, mean spectra)"),
}
"""name -> (module with add_arguments/run, one-line help)."""
NESTED = ("reproduce",)
"""Subcommands with subcommands of their own: their ``add_arguments(parser, argv)`` imports
only the one ``argv`` names."""


def _words(argv: Sequence[str]) -> list[str]:
    return [word for word in argv if not word.startswith("-")]


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The parser, with the options of the subcommand ``argv`` names (the others listed)."""
    parser = CommandParser(
        prog="tactile-rl",
        description="Curiosity-driven learning of tactile skills (Pape et al., 2012).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    words = _words(argv)
    chosen = words[0] if words else None
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        command = sub.add_parser(name, help=help_text, description=help_text)
        if name != chosen:
            continue
        module = importlib.import_module(module_name)
        if name in NESTED:
            module.add_arguments(command, words[1:])
        else:
            module.add_arguments(command)
        command.set_defaults(run=module.run)
    return parser


def cache_key(argv: Sequence[str]) -> str | None:
    """The option table's cache key for ``argv`` (None: nothing heavy to build)."""
    words = _words(argv)
    if not words or words[0] not in SUBCOMMANDS:
        return None
    if words[0] in NESTED:
        return "-".join(words[:2]) if len(words) > 1 else None
    return words[0]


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
    key = cache_key(argv)
    spec = None if key is None else cli_cache.load(key)
    if spec is not None:
        cli_cache.rebuild(spec).parse_args(argv)  # --help and argument errors exit here
    parser = build_parser(argv)
    if key is not None and spec is None:
        cli_cache.save(key, parser)
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except (ValueError, FileNotFoundError, FileExistsError) as error:  # say what was wrong
        print(f"tactile-rl {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tactile-rl {args.command}: interrupted (Ctrl-C)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
