"""The options that choose where repeated work runs (``--workers``, ``--ray``), standard
library only; the executors themselves are :mod:`tactile_rl.trainers.executors`.
"""

from __future__ import annotations

import argparse

from tactile_rl.trainers.options.values import integer_at_least

LOCAL_RAY = "local"
"""``--ray`` without an address: start a local Ray instance."""


def add_executor_arguments(parser: argparse.ArgumentParser, workers: int = 2) -> None:
    """``--workers N`` and ``--ray [ADDRESS]``, the options that choose the executor."""
    parser.add_argument("--workers", type=integer_at_least(1), default=workers,
                        help=f"local processes, one torch thread each (default: {workers}; "
                             f"1: run in this process)")
    parser.add_argument("--ray", nargs="?", const=LOCAL_RAY, default=None, metavar="ADDRESS",
                        help="run the units on Ray (pip install 'tactile-rl[ray]'): a local "
                             "instance, or the cluster at ADDRESS (e.g. ray://HEAD:10001; the "
                             "output folder must be on a file system every node shares)")
