"""One script per figure of the paper; each writes a PNG and the JSON of its numbers.

Each module has ``add_arguments(parser)`` and ``run(args) -> int``; ``tactile-rl reproduce``
lists them, and ``python -m trainers.experiments.<name>`` runs one directly.
"""

from __future__ import annotations

import argparse
import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from typing import Generic, TypeVar

import torch

Job = TypeVar("Job")
Result = TypeVar("Result")


def run_as_script(add_arguments: Callable[[argparse.ArgumentParser], None],
                  run: Callable[[argparse.Namespace], int], doc: str | None,
                  argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` with the module's options and run it (for ``python -m ...``)."""
    parser = argparse.ArgumentParser(description=(doc or "").splitlines()[0] if doc else None)
    add_arguments(parser)
    return int(run(parser.parse_args(argv)))


def iter_jobs(function: Callable[[Job], Result], jobs: Sequence[Job],
              workers: int) -> Iterator[tuple[int, Result]]:
    """``(index, function(jobs[index]))`` for every job, in the order they finish, in
    ``workers`` spawned processes of one torch thread each when more than one (as
    :func:`map_jobs`), so that a long experiment can keep each result as it comes."""
    if workers <= 1 or not jobs:  # nothing to share: no pool to start
        for index, job in enumerate(jobs):
            yield index, function(job)
        return
    with multiprocessing.get_context("spawn").Pool(
            workers, initializer=torch.set_num_threads, initargs=(1,)) as pool:
        yield from pool.imap_unordered(_Indexed(function), list(enumerate(jobs)), chunksize=1)
        pool.close()
        pool.join()


class _Indexed(Generic[Job, Result]):
    """``(index, job) -> (index, function(job))``, picklable for the spawned workers."""

    def __init__(self, function: Callable[[Job], Result]) -> None:
        self.function = function

    def __call__(self, item: tuple[int, Job]) -> tuple[int, Result]:
        return item[0], self.function(item[1])


def map_jobs(function: Callable[[Job], Result], jobs: Sequence[Job],
             workers: int) -> list[Result]:
    """``[function(job) for job in jobs]``, in ``workers`` spawned processes when more than
    one, each of one torch thread: two processes of two threads each contend for the two
    cores and made every small op about 10x slower (measured)."""
    if workers <= 1:
        return [function(job) for job in jobs]
    with multiprocessing.get_context("spawn").Pool(
            workers, initializer=torch.set_num_threads, initargs=(1,)) as pool:
        results = pool.map(function, jobs, chunksize=1)
        pool.close()  # let the workers exit on their own before the pool is torn down
        pool.join()
    return results
