"""``tactile-rl sweep``'s options, built from light modules only; the command is
:mod:`tactile_rl.trainers.sweep`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tactile_rl.trainers.locations import RUNS_ROOT
from tactile_rl.trainers.options.executor import add_executor_arguments
from tactile_rl.trainers.run_summary import FIGURES
from tactile_rl.trainers.sweep_grid import check_sweep_arguments, seeds_option

COMMANDS = {"explore": "tactile_rl.trainers.explore", "exploit": "tactile_rl.trainers.exploit"}
"""The commands a sweep runs -> their modules (``add_arguments``, ``run``)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--command", choices=list(COMMANDS), default="explore",
                        dest="sweep_command",
                        help="the command each cell runs (default: explore)")
    parser.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                        help="an option of the command and its values (repeatable; one value "
                             "fixes it), e.g. --grid inskills=4,7,10 --grid w_q=0.1,0.2")
    parser.add_argument("--seeds", default="0", metavar="SEEDS", type=seeds_option,
                        help="the seeds of every grid point: ranges and lists, e.g. 0-19 or "
                             "0,3,7 (default: 0)")
    parser.add_argument("--sweep-dir", type=Path, default=None,
                        help=f"the sweep folder (default: {RUNS_ROOT}/sweep-<command>-<keys>)")
    parser.add_argument("--plot-figure", default=None, choices=FIGURES, metavar="FIGURE",
                        help=f"the summary figure to plot: {', '.join(FIGURES)} (default: "
                             f"coverage_episode for explore, task_success for exploit)")
    parser.add_argument("--plot-against", default=None, metavar="KEY",
                        help="the grid key on the plot's x axis (default: the first key with "
                             "more than one value)")
    add_executor_arguments(parser)


def check_arguments(args: argparse.Namespace) -> None:
    """The grid, parsed and checked as the command parses each cell (before torch)."""
    check_sweep_arguments(args)
