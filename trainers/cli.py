"""The ``tactile-rl`` command line.

Each subcommand lives in its own module and registers an ``add_arguments(parser)`` and a
``run(args) -> int``; this file only lists them, so ``tactile-rl --help`` shows exactly the
subcommands that exist.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("trainers.demo", "the main job: curious exploration of the chain walk, Figs. 3-4"),
    "explore": ("trainers.explore",
                "curious exploration of the chain walk or the simulated finger (--resume)"),
    "exploit": ("trainers.exploit", "learn an external task with saved skills, or from scratch"),
    "emulate": ("trainers.emulate", "serve the simulated finger over the real finger's serial "
                "and UDP protocols, with fault injection"),
    "calibrate": ("trainers.calibrate", "measure the finger's encoder calibration by driving "
                  "both motors to their limits"),
    "reproduce": ("trainers.reproduce", "regenerate one of the paper's figures (PNG + JSON)"),
    "cluster": ("trainers.cluster", "cluster a folder of recordings offline with the agent's "
                "spectrum and abstractor (purity, ARI, confusion, mean spectra)"),
}
"""name -> (module with add_arguments/run, one-line help)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tactile-rl",
        description="Curiosity-driven learning of tactile skills (Pape et al., 2012).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        command = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(command)
        command.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except (ValueError, FileNotFoundError, FileExistsError) as error:  # say what was wrong
        print(f"tactile-rl {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
