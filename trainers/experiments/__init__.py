"""One script per figure of the paper; each writes a PNG and the JSON of its numbers.

Each module has ``add_arguments(parser)`` and ``run(args) -> int``; ``tactile-rl reproduce``
lists them, and ``python -m tactile_rl.trainers.experiments.<name>`` runs one directly. Those that
repeat
an experiment many times hand the repeats to one executor (:mod:`tactile_rl.trainers.executors`:
local
processes or Ray) and keep the finished ones for ``--resume`` (:mod:`tactile_rl.trainers.units`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence


def run_as_script(add_arguments: Callable[[argparse.ArgumentParser], None],
                  run: Callable[[argparse.Namespace], int], doc: str | None,
                  argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` with the module's options and run it (for ``python -m ...``)."""
    parser = argparse.ArgumentParser(description=(doc or "").splitlines()[0] if doc else None)
    add_arguments(parser)
    return int(run(parser.parse_args(argv)))
