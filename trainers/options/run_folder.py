"""The options every training command shares (``explore``, ``exploit``): the run folder,
``--resume``, the checkpoints kept and the progress bar (standard library only; the run
folder's rules are :mod:`tactile_rl.trainers.run`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tactile_rl.trainers.locations import RUNS_ROOT

DEFAULT_KEEP = 3
"""Periodic checkpoints kept besides ``last.pt`` (``--keep-checkpoints``)."""


def add_run_arguments(parser: argparse.ArgumentParser, default_dir: str) -> None:
    """The options every training command shares: ``--run-dir``, ``--resume``,
    ``--keep-checkpoints`` and ``--quiet`` (``--checkpoint-every`` is each command's own, for
    its default).

    Args:
        parser: the command's parser.
        default_dir: the default folder's name under ``./runs``, for the help.
    """
    parser.add_argument("--run-dir", type=Path, default=None,
                        help=f"the run folder (default: {RUNS_ROOT}/{default_dir} under the "
                             f"current folder)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --run-dir from its last.pt")
    parser.add_argument("--keep-checkpoints", type=int, default=DEFAULT_KEEP, metavar="N",
                        help=f"periodic checkpoints kept besides last.pt (default: "
                             f"{DEFAULT_KEEP}; 0: last.pt only)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


LOGGERS = ("csv", "tensorboard", "wandb", "mlflow")
"""TorchRL's loggers (``torchrl.record.loggers.get_logger``); all but csv need their package."""
LOGGER_PACKAGES = {"tensorboard": "tensorboard", "wandb": "wandb", "mlflow": "mlflow"}
"""The package each logger needs (``pip install NAME``)."""


def check_logger(kind: str | None) -> None:
    """Refuse ``--logger KIND`` whose package is not installed (before the run starts)."""
    import importlib.util

    package = LOGGER_PACKAGES.get(kind or "")
    if package is not None and importlib.util.find_spec(package) is None:
        raise ValueError(f"--logger {kind} needs the {package} package (pip install "
                         f"{package}), which is not installed; --logger csv needs nothing")


def add_logger_argument(parser: argparse.ArgumentParser) -> None:
    """``--logger KIND``: every numeric metric also to a TorchRL logger, under RUN/logs."""
    parser.add_argument("--logger", default=None, choices=LOGGERS,
                        help="also log every episode's numeric metrics with TorchRL's logger "
                             "of this kind, under the run folder's logs/ (csv needs nothing "
                             "more; tensorboard, wandb and mlflow their own package)")
