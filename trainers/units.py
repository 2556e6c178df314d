"""An experiment's finished work units, kept on disk so that ``--resume`` does only the rest.

The figures that repeat one experiment many times (the chain-walk study, Figures 5 and 12,
the released skill sets) hand their units to one executor (:mod:`tactile_rl.trainers.executors`)
through
:func:`run_units`. Each finished unit's result is written at once (atomically, as JSON) to
``<folder>/<key>.json``, beside ``settings.json``, the settings the units were made with. A
rerun with ``resume`` loads the units found there (after checking the settings are the same)
and runs only the missing ones; without ``resume`` the folder starts afresh. A unit's result
is the same wherever it ran, so a resumed experiment gives the same numbers as one run.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from tactile_rl.atomic import write_text_atomically
from tactile_rl.trainers.executors import Executor, LocalExecutor

Job = TypeVar("Job")

SETTINGS_FILE = "settings.json"


class UnitStore:
    """The folder of one experiment's finished units.

    Args:
        folder: where the units are kept.
        settings: what the units depend on (JSON values); a resume must have the same.
        resume: keep the units already there (else start afresh).
    """

    def __init__(self, folder: Path, settings: dict[str, Any], resume: bool) -> None:
        self.folder = folder
        settings = json.loads(json.dumps(settings))  # as it reads back (tuples as lists)
        saved_path = folder / SETTINGS_FILE
        if resume and saved_path.is_file():
            saved = json.loads(saved_path.read_text())
            if saved != settings:
                changed = sorted(k for k in set(saved) | set(settings)
                                 if saved.get(k) != settings.get(k))
                raise ValueError(f"--resume: the units in {folder} were made with other "
                                 f"settings ({', '.join(changed)} differ); run without "
                                 f"--resume to start afresh")
        folder.mkdir(parents=True, exist_ok=True)
        if not resume:
            for path in folder.glob("*.json"):
                path.unlink()
        write_text_atomically(saved_path, json.dumps(settings, indent=1) + "\n")

    def path(self, key: str) -> Path:
        if not re.fullmatch(r"[\w.,=+-]+", key):
            raise ValueError(f"unit key {key!r} is not a plain file name")
        return self.folder / f"{key}.json"

    def has(self, key: str) -> bool:
        """Whether the unit has finished (its result is stored)."""
        return self.path(key).is_file()

    def load(self, key: str) -> Any | None:
        """The unit's stored result (None if it has not finished)."""
        path = self.path(key)
        return json.loads(path.read_text())["result"] if path.is_file() else None

    def save(self, key: str, result: Any) -> None:
        write_text_atomically(self.path(key), json.dumps({"key": key, "result": result}) + "\n")


def progress_printer(label: str) -> Callable[[str, Any, int, int], None]:
    """A ``progress`` for :func:`run_units` that prints ``label: done/total key (seconds)``
    after each unit, the seconds counted from this call."""
    start = time.perf_counter()

    def progress(key: str, _: Any, done: int, total: int) -> None:
        print(f"{label}: {done}/{total} {key} ({time.perf_counter() - start:.0f} s)",
              flush=True)

    return progress


def run_units(function: Callable[[Job], Any], jobs: Sequence[tuple[str, Job]],
              executor: Executor | None = None, store: UnitStore | None = None,
              progress: Callable[[str, Any, int, int], None] | None = None) -> dict[str, Any]:
    """``{key: function(job)}`` for every ``(key, job)``, the stored units loaded and the
    rest run on ``executor`` (default: this process), each stored as it finishes.

    Args:
        function: a unit; its result must be JSON values when there is a ``store`` (it is
            returned as it reads back from JSON either way, so a resumed run is the same).
        jobs: the units, each with a key unique among them (a file name).
        progress: called with ``(key, result, finished, to run)`` after each unit that
            ran.
    """
    executor = executor or LocalExecutor(1)
    results: dict[str, Any] = {}
    todo = []
    for key, job in jobs:
        stored = None if store is None else store.load(key)
        if stored is not None:
            results[key] = stored
        else:
            todo.append((key, job))
    try:
        for count, (index, result) in enumerate(
                executor.imap(function, [job for _, job in todo]), 1):
            key = todo[index][0]
            result = json.loads(json.dumps(result))
            if store is not None:
                store.save(key, result)
            results[key] = result
            if progress is not None:
                progress(key, result, count, len(todo))
    except KeyboardInterrupt:  # the executor has stopped the units running
        if store is not None:
            print(f"interrupted: {len(results)} of {len(jobs)} units are finished and kept in "
                  f"{store.folder}; the {len(jobs) - len(results)} others run again with "
                  f"--resume", flush=True)
        raise
    return {key: results[key] for key, _ in jobs}
