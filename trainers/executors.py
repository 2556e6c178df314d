"""Where a sweep's work units run: local processes (the default) or Ray (``--ray``).

Every experiment with many independent units (the sweep command's cells, the chain-walk
study's runs, Figure 5's batches of repeats, Figure 12's runs, the released skill sets) hands
them to one executor, which calls ``function(job)`` for each and yields ``(index, result)`` in
the order they finish:

- :class:`LocalExecutor`: ``workers`` processes of one torch thread each (two processes of
  two threads each contend for two cores and made every small op about 10x slower,
  measured); one worker runs the jobs in this process, one after another. On Linux the
  workers are forked, so they start with this process's modules (a spawned worker spent about
  9 s importing torch, TorchRL and the kernels before its first unit, measured), and with
  its logging set-up and standard streams (a worker prints where this process prints).
  Elsewhere, and in a process that has started Ray (whose client threads hold locks a forked
  child would inherit held), they are spawned.
- :class:`RayExecutor`: one Ray task per unit, each holding one CPU and one torch thread, on
  a local Ray instance (``--ray``) or an existing cluster (``--ray ADDRESS``). Ray is the
  optional extra ``pip install 'tactile-rl[ray]'``, imported only when asked for.

A unit's result does not depend on where it ran: the units are seeded from their job alone.
A unit is what the engine runs at once (a batch of repeats where the agents run batched), so
the per-task overhead of either executor is paid per batch, not per seed.

With ``errors=True`` a unit that raises (or whose worker process dies) is yielded as a
:class:`Failure` instead of ending the iteration, so a sweep can record it and go on.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import multiprocessing
import signal
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from tactile_rl.trainers.options.executor import LOCAL_RAY

Job = TypeVar("Job")
Result = TypeVar("Result")



@dataclass(frozen=True)
class Failure:
    """A unit that raised: the error's one-line description and its traceback."""

    error: str
    traceback: str

    @classmethod
    def of(cls, error: BaseException) -> Failure:
        return cls(f"{type(error).__name__}: {error}",
                   "".join(traceback.format_exception(error)))


def one_thread() -> None:
    """A worker's set-up: one torch thread (see the module doc)."""
    import torch

    torch.set_num_threads(1)


def local_worker() -> None:
    """A local pool worker's set-up: one torch thread, and (on Linux) killed with the process
    that started it, so that a sweep killed outright leaves no worker finishing a unit behind
    it (its rerun would find that unit's run folder locked)."""
    one_thread()
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


class Executor(Protocol):
    """Runs ``function`` on every job and yields ``(index, result)`` as they finish (the
    result, or with ``errors`` a :class:`Failure` for a unit that failed)."""

    def imap(self, function: Callable[[Job], Result], jobs: Sequence[Job], *,
             errors: bool = False) -> Iterator[tuple[int, Any]]: ...

    def describe(self) -> str: ...


def start_method() -> str:
    """How :class:`LocalExecutor` starts its workers: ``fork`` on Linux unless this process
    has started Ray, else ``spawn`` (see the module doc)."""
    if not sys.platform.startswith("linux"):
        return "spawn"
    ray = sys.modules.get("ray")
    if ray is not None and getattr(ray, "is_initialized", lambda: False)():
        return "spawn"
    return "fork"


class LocalExecutor:
    """``workers`` processes of one torch thread each (1: this process), forked on Linux.

    Args:
        workers: processes; with 1 the jobs run here, one after another.
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"--workers must be >= 1, got {workers}")
        self.workers = workers

    def describe(self) -> str:
        return (f"{self.workers} local processes" if self.workers > 1
                else "this process")

    def imap(self, function: Callable[[Job], Result], jobs: Sequence[Job], *,
             errors: bool = False) -> Iterator[tuple[int, Any]]:
        if self.workers == 1 or len(jobs) <= 1:  # nothing to share: no pool to start
            for index, job in enumerate(jobs):
                try:
                    yield index, function(job)
                except Exception as error:
                    if not errors:
                        raise
                    yield index, Failure.of(error)
            return
        context = multiprocessing.get_context(start_method())
        with concurrent.futures.ProcessPoolExecutor(
                min(self.workers, len(jobs)), mp_context=context,
                initializer=local_worker) as pool:
            futures = {pool.submit(function, job): index for index, job in enumerate(jobs)}
            try:
                for future in concurrent.futures.as_completed(futures):
                    yield futures[future], _outcome(future, errors)
            finally:  # a consumer that stops early (or Ctrl-C) leaves nothing queued
                for future in futures:
                    future.cancel()


def _outcome(future: concurrent.futures.Future[Any], errors: bool) -> Any:
    """The future's result, or its error as a :class:`Failure` (``errors``) or raised.
    A worker that died (``BrokenProcessPool``) fails every unit it left unfinished."""
    error = future.exception()
    if error is None:
        return future.result()
    if not errors:
        raise error
    return Failure.of(error)


class RayExecutor:
    """One Ray task per unit, one CPU and one torch thread each.

    Args:
        address: ``"local"`` (:data:`LOCAL_RAY`): start a local Ray instance of ``num_cpus``
            CPUs (default: all of this machine's); otherwise the address of a running cluster
            (``ray://HEAD:10001``, ``HEAD:6379`` or ``auto``). An instance already started in
            this process (``ray.init`` called before) is used as it is.
        num_cpus: a local instance's CPUs.
    """

    def __init__(self, address: str = LOCAL_RAY, num_cpus: int | None = None) -> None:
        self.address = address
        self.num_cpus = num_cpus

    def describe(self) -> str:
        where = "a local Ray instance" if self.address == LOCAL_RAY else f"Ray at {self.address}"
        return where

    def _ray(self) -> Any:
        try:
            import ray
        except ImportError:
            raise ValueError("--ray needs Ray: pip install 'tactile-rl[ray]'") from None
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"log_to_driver": False, "include_dashboard": False,
                                      "configure_logging": False}
            if self.address == LOCAL_RAY:
                kwargs["num_cpus"] = self.num_cpus
            else:
                kwargs["address"] = self.address
            try:
                ray.init(**kwargs)
            except (ConnectionError, RuntimeError) as error:
                raise ValueError(f"--ray {self.address}: cannot connect to the Ray cluster: "
                                 f"{error}") from None
        return ray

    def imap(self, function: Callable[[Job], Result], jobs: Sequence[Job], *,
             errors: bool = False) -> Iterator[tuple[int, Any]]:
        if not jobs:
            return
        ray = self._ray()
        remote = ray.remote(num_cpus=1, max_retries=0)(_one_thread_call)
        shared = ray.put(function)  # sent once, not with every unit
        pending = {remote.remote(shared, job): index for index, job in enumerate(jobs)}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    index = pending.pop(ref)
                    try:
                        yield index, ray.get(ref)
                    except Exception as error:
                        if not errors:
                            raise _cause(error) from None
                        yield index, Failure.of(_cause(error))
        finally:
            for ref in pending:  # a consumer that stops early leaves nothing running
                ray.cancel(ref, force=True)


def _cause(error: BaseException) -> BaseException:
    """The unit's own exception inside a ``RayTaskError`` (Ray's own errors as they are)."""
    cause = getattr(error, "cause", None)
    return cause if isinstance(cause, BaseException) else error


def _one_thread_call(function: Callable[[Job], Result], job: Job) -> Result:
    """``function(job)`` in a Ray worker set to one torch thread."""
    one_thread()
    return function(job)


def executor_from_args(args: argparse.Namespace) -> Executor:
    """The executor ``--workers`` and ``--ray`` ask for."""
    if getattr(args, "ray", None):
        return RayExecutor(args.ray)
    return LocalExecutor(args.workers)
