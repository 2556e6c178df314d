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

Ctrl-C (``SIGINT``, to this process or to its whole process group, as a terminal sends it)
stops the iteration: no unit starts after it, the units running are interrupted, and
``imap`` raises ``KeyboardInterrupt`` within :data:`STOP_GRACE_S` seconds (plus a second to
kill what is left). The local workers ignore ``SIGINT`` themselves (so a terminal's Ctrl-C
does not reach a unit twice, nor a waiting worker at all, which printed a traceback): this
process tells each worker once, by ``SIGTERM``, which raises ``KeyboardInterrupt`` in the
unit it is running (a run checkpoints and ends, as on Ctrl-C) and makes it refuse every unit
still queued. A worker not done after the grace period is killed. On Ray the running tasks
are cancelled (a ``KeyboardInterrupt`` in the task), then killed after the grace period. A
second Ctrl-C while this happens kills the workers and exits at once (status 130).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from tactile_rl.trainers.options.executor import LOCAL_RAY

Job = TypeVar("Job")
Result = TypeVar("Result")
STOP_GRACE_S = 3.0
"""How long, after Ctrl-C, the units running have to end by themselves before their
workers are killed."""
EXIT_INTERRUPTED = 130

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


class WorkerState:
    """A local worker's own state: whether it was told to stop, and whether it is running
    a unit (its ``SIGTERM`` handler raises ``KeyboardInterrupt`` only into a unit)."""

    stopping = False
    running = False


def _stop_worker(signum: int, frame: Any) -> None:
    """A local worker's ``SIGTERM``: run no more units; interrupt the one running."""
    WorkerState.stopping = True
    if WorkerState.running:
        raise KeyboardInterrupt


def local_worker() -> None:
    """A local pool worker's set-up: one torch thread; Ctrl-C ignored and ``SIGTERM`` as
    the stop (see the module doc); and (on Linux) killed with the process that started it,
    so that a sweep killed outright leaves no worker finishing a unit behind it (its rerun
    would find that unit's run folder locked)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop_worker)
    one_thread()
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def _unit_in_worker(function: Callable[[Job], Result], job: Job) -> Result:
    """``function(job)`` in a local worker, unless the worker was told to stop."""
    if WorkerState.stopping:
        raise KeyboardInterrupt  # queued before the stop: not started
    WorkerState.running = True
    try:
        return function(job)
    finally:
        WorkerState.running = False


def exit_on_second_interrupt(kill: Callable[[], None]) -> None:
    """From now on, a Ctrl-C calls ``kill`` and exits at once with status 130."""
    def second(signum: int, frame: Any) -> None:
        kill()
        print("interrupted again: stopped at once", file=sys.stderr, flush=True)
        os._exit(EXIT_INTERRUPTED)

    if threading.current_thread() is threading.main_thread():  # where signals are handled
        signal.signal(signal.SIGINT, second)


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
        pool = concurrent.futures.ProcessPoolExecutor(
            min(self.workers, len(jobs)), mp_context=context, initializer=local_worker)
        futures = {pool.submit(_unit_in_worker, function, job): index
                   for index, job in enumerate(jobs)}
        stop = PoolStop(pool)  # once the workers have started
        previous = stop.catch_ctrl_c()
        try:
            for future in concurrent.futures.as_completed(futures):
                yield futures[future], _outcome(future, errors)
        finally:  # done, Ctrl-C wherever it landed, or a consumer that stopped early
            stop.finish(list(futures))
            if previous is not None:
                signal.signal(signal.SIGINT, previous)


class PoolStop:
    """How a local pool is stopped: no unit starts after the stop, the units running are
    interrupted (``SIGTERM`` to their workers: ``KeyboardInterrupt`` in the unit) and given
    :data:`STOP_GRACE_S` to end, then their workers are killed. The pool's own shutdown
    cancels the units queued (this never cancels a future itself: the pool's manager thread
    of Python 3.11 fails on a cancelled future when a worker is killed).

    Ctrl-C while the pool runs (:meth:`catch_ctrl_c`) tells the workers at once, wherever
    the ``KeyboardInterrupt`` then lands in this process; a second Ctrl-C kills them and exits.
    """

    def __init__(self, pool: concurrent.futures.ProcessPoolExecutor) -> None:
        self.pool = pool
        self.told = False
        self.workers = list((getattr(pool, "_processes", None) or {}).values())
        """The pool's worker processes (forked when the first unit was submitted; the pool
        forgets them when it shuts down)."""

    def processes(self) -> list[Any]:
        return [*self.workers, *(p for p in (getattr(self.pool, "_processes", None) or {})
                                 .values() if p not in self.workers)]

    def tell(self) -> None:
        """``SIGTERM`` to every worker, once."""
        if self.told:
            return
        self.told = True
        self.pool.shutdown(wait=False, cancel_futures=True)  # nothing queued starts
        for process in self.processes():
            if process.is_alive():
                with contextlib.suppress(OSError):
                    os.kill(process.pid, signal.SIGTERM)

    def kill(self) -> None:
        for process in self.processes():
            if process.is_alive():
                process.kill()

    def on_ctrl_c(self, signum: int, frame: Any) -> None:
        self.tell()
        exit_on_second_interrupt(self.kill)
        raise KeyboardInterrupt

    def catch_ctrl_c(self) -> Any:
        """Handle Ctrl-C with :meth:`on_ctrl_c` (in the main thread, where signals are
        handled); the handler it replaces, to restore, or None."""
        if threading.current_thread() is not threading.main_thread():
            return None
        previous = signal.getsignal(signal.SIGINT)
        signal.signal(signal.SIGINT, self.on_ctrl_c)
        return previous

    def finish(self, futures: list[concurrent.futures.Future[Any]]) -> None:
        """Stop the pool (at once if nothing is left to run) and wait for its shutdown."""
        unfinished = [f for f in futures if not f.done()]
        if unfinished or self.told:
            self.tell()
            deadline = time.monotonic() + STOP_GRACE_S  # polled: wait() is not woken by a
            while time.monotonic() < deadline and not all(f.done() for f in unfinished):
                time.sleep(0.02)  # future the pool cancels, only by one that ends
            workers = self.processes()
            for process in workers:  # the pool sends each idle worker its end
                process.join(max(0.1, STOP_GRACE_S / 3))
            if any(process.is_alive() for process in workers):
                self.kill()
        self.pool.shutdown(wait=True, cancel_futures=True)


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
        self.started = False
        """Whether this executor started Ray (and so shuts it down after Ctrl-C)."""

    def describe(self) -> str:
        where = "a local Ray instance" if self.address == LOCAL_RAY else f"Ray at {self.address}"
        return where

    def _ray(self) -> Any:
        try:
            import ray
        except ImportError:
            raise ValueError("--ray needs Ray: pip install 'tactile-rl[ray]'") from None
        if not ray.is_initialized():
            self.started = True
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
        previous = None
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
        except KeyboardInterrupt:
            def kill() -> None:
                with contextlib.suppress(Exception):  # Ray may be shut down already
                    for ref in list(pending):
                        ray.cancel(ref, force=True)

            previous = signal.getsignal(signal.SIGINT)
            exit_on_second_interrupt(kill)
            for ref in pending:  # a KeyboardInterrupt in each running task, queued ones dropped
                ray.cancel(ref)
            if pending:
                ray.wait(list(pending), num_returns=len(pending), timeout=STOP_GRACE_S)
            kill()
            pending.clear()
            if self.started:  # its processes end with it (else at exit, slower)
                ray.shutdown()
            raise
        finally:
            for ref in pending:  # a consumer that stops early leaves nothing running
                ray.cancel(ref, force=True)
            if previous is not None:
                signal.signal(signal.SIGINT, previous)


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
