"""``tactile-rl demo``'s options (standard library only); the command is
:mod:`tactile_rl.trainers.demo`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tactile_rl.trainers.options.values import integer_at_least


def add_arguments(parser: argparse.ArgumentParser) -> None:
    which = parser.add_mutually_exclusive_group()  # one demo at a time
    which.add_argument("--chain-walk", action="store_true",
                       help="curious exploration of the chain walk (Figures 3 and 4) instead")
    which.add_argument("--random-walk", action="store_true",
                       help="learn a model from a random walk and solve the goal task instead")
    parser.add_argument("--steps", type=integer_at_least(1), default=2000,
                        help="random-walk length")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("figures"))
