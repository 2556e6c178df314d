"""The one run loop behind ``explore``, ``exploit``, the sweeps and the figures.

A run is a :class:`RunSpec`: what it is (its kind and configuration), how its agent and world
are built, the mode its episodes run in (curious, or a task's), and its metrics. :func:`run`
owns everything around the episodes, written once:

- the run folder (:mod:`tactile_rl.trainers.run`): its lock, the resume checks (kind,
  configuration, budget, metrics rows), ``config.json``, ``metrics.csv`` row by row, periodic
  checkpoints and ``last.pt``;
- the states covered (``states_covered`` in every run's metrics: the distinct RL states
  visited so far, kept in the checkpoint so a resume counts on);
- the progress bar, and Ctrl-C (:class:`tactile_rl.trainers.run.RunInterrupted`, naming the
  checkpoint to resume from).

What a command adds comes in as :class:`Callback` objects (the model: MushroomRL's ``Core``
and SB3's callbacks): the real finger's monitor, a TorchRL logger
(:class:`LoggerCallback`), the figures a run draws at its end. Without a folder
(``run_dir=None``) the same loop runs in memory, as the figures' repeats do.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from tactile_rl.agent import CURIOUS, CuriousAgent, EpisodeResult, World
from tactile_rl.trainers.checkpoint import load_checkpoint
from tactile_rl.trainers.run import (
    MetricsLog,
    RunFolder,
    RunFolderError,
    RunInterrupted,
    check_budget,
    check_keep,
    check_same_config,
    metrics_up_to,
    open_run,
    require_kind,
    save_run_checkpoint,
    write_config,
)


@dataclass
class Run:
    """A run under way: what the loop and its callbacks share."""

    spec: RunSpec
    agent: CuriousAgent
    world: World
    folder: RunFolder | None
    rows: list[dict[str, Any]]
    """Every episode's metrics row so far (those of a resumed run read back as text)."""
    covered: np.ndarray
    """``[B, S]`` bool: the RL states each agent has visited."""
    checkpointed: int | None
    """The episode ``last.pt`` holds (None: none written yet)."""


class Callback:
    """What a command adds to the loop; every hook does nothing by default."""

    fields: tuple[str, ...] = ()
    """Metrics columns this callback fills in (in :meth:`on_episode`)."""
    checkpoint_every_episode = False
    """Whether ``last.pt`` must be written after every episode (the real finger)."""

    def setup(self, run_dir: Path | None) -> AbstractContextManager[Any]:
        """Entered before the world is built, left when the run ends (a log file)."""
        return contextlib.nullcontext()

    def on_start(self, run: Run) -> None:
        """The agent and world are built (and restored on resume)."""

    def around_episode(self, run: Run, episode: int) -> AbstractContextManager[Any]:
        """Entered around episode ``episode``'s steps (a fault monitor)."""
        return contextlib.nullcontext()

    def on_episode(self, run: Run, result: EpisodeResult, row: dict[str, Any]) -> None:
        """An episode ended; ``row`` (its metrics, not yet written) may be added to."""

    def on_checkpoint(self, run: Run, episode: int) -> None:
        """``last.pt`` now holds ``episode``."""

    def on_end(self, run: Run) -> None:
        """Every episode of the budget has run."""

    def close(self, run: Run | None) -> None:
        """The run ends, however it ends (``run`` is None if it failed before its start)."""


@dataclass
class RunSpec:
    """What the loop runs.

    Attributes:
        kind: the checkpoint's kind (:data:`tactile_rl.trainers.run.EXPLORATION`, ...).
        command: the command that makes such runs (``explore``), for messages.
        config: the run's configuration as plain values (``config.json``, the checkpoint).
        free: fields of ``config`` a resume may change (the budget, the hardware's address).
        episodes: the budget.
        checkpoint_every: episodes between periodic checkpoints.
        build: makes the agent and its world (given the run folder, or None).
        row: agent b's metrics of an episode, ``row(run, result, b)`` (the loop adds
            ``episode`` and ``states_covered``).
        fields: the metrics columns, ``episode`` first.
        mode: the episodes' mode (curious, or task).
        name: the progress bar's label when the run has no folder.
        setup_line: printed before a long set-up (None: nothing).
        read_row: types a metrics row read back on resume (default: kept as text).
        agents: the agents in lockstep; ``metrics.csv`` has a row per agent and episode.
    """

    kind: str
    command: str
    config: dict[str, Any]
    free: tuple[str, ...]
    episodes: int
    checkpoint_every: int
    build: Callable[[Path | None], tuple[CuriousAgent, World]]
    row: Callable[[Run, EpisodeResult, int], dict[str, Any]]
    fields: Sequence[str]
    mode: str = CURIOUS
    name: str = "run"
    setup_line: str | None = None
    read_row: Callable[[dict[str, str]], dict[str, Any]] = field(default=dict)
    agents: int = 1


def run(spec: RunSpec, run_dir: Path | None = None, *, resume: bool = False, quiet: bool = True,
        keep: int = 3, callbacks: Sequence[Callback] = ()) -> Run:
    """Run (or continue) ``spec`` in the folder ``run_dir`` (None: in memory).

    Args:
        resume: continue from ``run_dir``'s ``last.pt`` (checked against ``spec`` first).
        quiet: no progress bar and no set-up line.
        keep: periodic checkpoints kept besides ``last.pt``.
        callbacks: what the command adds.

    Raises:
        RunInterrupted: Ctrl-C in a run with a folder (``last.pt`` at the last checkpoint).
        RunFolderError: the folder cannot be used as asked (in use, holds another run, ...).
    """
    check_keep(keep)
    if run_dir is None:
        if resume:
            raise ValueError("resume needs a run folder")
        return _run(spec, None, None, quiet, keep, callbacks)
    with open_run(run_dir, resume=resume) as folder:
        checkpoint = None
        if resume:
            checkpoint = load_checkpoint(folder.last)
            require_kind(checkpoint, folder.last, (spec.kind,), f"{spec.command} --resume")
            saved, wanted = dict(saved_config(checkpoint)), dict(spec.config)
            for name in spec.free:
                saved.pop(name, None), wanted.pop(name, None)
            check_same_config(folder, saved, wanted)
            check_budget(folder, int(checkpoint["episode"]), spec.episodes)
        return _run(spec, folder, checkpoint, quiet, keep, callbacks)


def saved_config(checkpoint: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's run configuration (an exploitation run's older files call it
    ``exploit_config``)."""
    return checkpoint["config"] if "config" in checkpoint else checkpoint["exploit_config"]


def fields_of(spec: RunSpec, callbacks: Sequence[Callback]) -> list[str]:
    """The metrics columns: the spec's, ``states_covered``, then the callbacks'."""
    return [*spec.fields, "states_covered", *(name for c in callbacks for name in c.fields)]


def _run(spec: RunSpec, folder: RunFolder | None, checkpoint: dict[str, Any] | None,
         quiet: bool, keep: int, callbacks: Sequence[Callback]) -> Run:
    run_dir = None if folder is None else folder.path
    current: Run | None = None
    with contextlib.ExitStack() as stack:
        try:
            for callback in callbacks:
                stack.enter_context(callback.setup(run_dir))
        except BaseException:  # every callback is closed, the ones set up before too
            _close_all(callbacks, lambda: None)
            raise
        # closed before the setups end (the real finger's log records its closing)
        stack.callback(_close_all, callbacks, lambda: current)
        if spec.setup_line and not quiet:
            print(spec.setup_line, flush=True)
        agent, world = spec.build(run_dir)
        if callable(getattr(world, "close", None)):  # a connection (the real finger's)
            stack.callback(world.close)  # type: ignore[attr-defined]
        fields = fields_of(spec, callbacks)
        covered = np.zeros((agent.size, agent.n_states), dtype=np.bool_)
        rows: list[dict[str, Any]] = []
        checkpointed = None
        if checkpoint is not None:
            assert folder is not None
            checkpointed = int(checkpoint["episode"])
            rows = [spec.read_row(r) for r in metrics_up_to(folder, checkpointed, fields,
                                                            per_episode=spec.agents)]
            agent.load_state_dict(checkpoint["agent"])
            world.load_state_dict(checkpoint["world"])
            if "covered" not in checkpoint:
                raise RunFolderError(f"{folder.last} was written before runs counted the "
                                     f"states they cover: it cannot be resumed by this "
                                     f"version; start a new run")
            covered = checkpoint["covered"].numpy().copy()
        current = Run(spec, agent, world, folder, rows, covered, checkpointed)
        for callback in callbacks:
            callback.on_start(current)
        log = None
        if folder is not None:
            write_config(folder, spec.config)
            log = stack.enter_context(MetricsLog(folder, fields, rows))
        _episodes(current, log, quiet, keep, callbacks)
        for callback in callbacks:
            callback.on_end(current)
    return current


def _episodes(run: Run, log: MetricsLog | None, quiet: bool, keep: int,
              callbacks: Sequence[Callback]) -> None:
    """The episode loop: a metrics row per episode, checkpoints every ``checkpoint_every``
    (and after every episode where a callback asks)."""
    spec, agent, folder = run.spec, run.agent, run.folder
    every_episode = any(c.checkpoint_every_episode for c in callbacks)
    remaining = range(int(agent.episode), spec.episodes)
    label = spec.name if folder is None else folder.path.name
    try:
        for _ in tqdm(remaining, disable=quiet or not remaining, desc=label, unit="episode"):
            episode = int(agent.episode) + 1
            with _around(run, episode, callbacks):
                result = agent.run_episode(run.world, mode=spec.mode)
            record = result.record
            rows = []
            for b in range(agent.size):
                run.covered[b, record.start_state[b]] = True
                run.covered[b, record.visited[b]] = True
                rows.append({"episode": episode, **spec.row(run, result, b),
                             "states_covered": int(run.covered[b].sum())})
            for row in rows:
                for callback in callbacks:
                    callback.on_episode(run, result, row)
            run.rows += rows
            if folder is None or log is None:
                continue
            for row in rows:
                log.append(row)
            periodic = episode % spec.checkpoint_every == 0 or episode == spec.episodes
            if periodic or every_episode:
                payload = {"kind": spec.kind, "config": spec.config,
                           "agent": agent.state_dict(), "world": run.world.state_dict(),
                           "episode": episode, "covered": torch.from_numpy(run.covered.copy()),
                           "abstractor": getattr(agent.abstractor, "kind", None)}
                save_run_checkpoint(folder, payload, episode, periodic=periodic, keep=keep)
                run.checkpointed = episode
                for callback in callbacks:
                    callback.on_checkpoint(run, episode)
    except KeyboardInterrupt:
        if folder is None:
            raise
        raise RunInterrupted(int(agent.episode) + 1, folder.path, run.checkpointed) from None
    except OSError as error:  # a full disk, a folder made read-only while the run went on
        if folder is None or error.filename is None:
            raise
        kept = ("nothing was checkpointed yet" if run.checkpointed is None else
                f"the last good checkpoint is {folder.last} (episode {run.checkpointed}): "
                f"resume from it with --resume")
        raise OSError(error.errno, f"{error.strerror or error}; {kept}",
                      error.filename) from error


def _close_all(callbacks: Sequence[Callback], current: Callable[[], Run | None]) -> None:
    """Close every callback (the run as far as it got, or None)."""
    for callback in callbacks:
        callback.close(current())


@contextlib.contextmanager
def _around(run: Run, episode: int, callbacks: Sequence[Callback]) -> Iterator[None]:
    with contextlib.ExitStack() as stack:
        for callback in callbacks:
            stack.enter_context(callback.around_episode(run, episode))
        yield


class LoggerCallback(Callback):
    """Every numeric metric of every episode to a TorchRL ``Logger`` (``--logger csv`` or
    ``tensorboard``), under the run folder's ``logs/``.

    Args:
        kind: ``csv`` or ``tensorboard`` (torchrl's ``get_logger`` names).
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.logger: Any = None

    def on_start(self, run: Run) -> None:
        from torchrl.record.loggers import get_logger

        where = run.folder.path if run.folder is not None else Path.cwd()
        self.logger = get_logger(self.kind, logger_name=str(where / "logs"),
                                 experiment_name=run.spec.kind.replace(" ", "-"))

    def on_episode(self, run: Run, result: EpisodeResult, row: dict[str, Any]) -> None:
        """Each numeric metric under its name (``seed<s>/<name>`` for agents in lockstep)."""
        prefix = f"seed{row['seed']}/" if "seed" in row else ""
        for name, value in row.items():
            number = _number(value)
            if number is not None and name not in ("episode", "seed"):
                self.logger.log_scalar(prefix + name, number, step=int(row["episode"]))


def _number(value: Any) -> float | None:
    """A metric as a number, if it is one (metrics hold text such as ``I1;X`` too)."""
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, (int, float)):
        return float(value)
    try:
        return float(value)
    except (TypeError, ValueError):
        return None
