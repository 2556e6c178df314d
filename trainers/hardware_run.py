"""What ``tactile-rl explore --env finger-hw`` adds to an exploration run on the real finger.

- **The calibration**: ``--calibration FILE``, else the run folder's ``calibration.json``,
  else measured now by driving both motors to their limits (as ``tactile-rl calibrate``) and
  saved there, so a resumed run uses the same one.
- **Lost windows are not faults**: a step whose MEMS window was lost is recorded without its
  sensor reading (see :mod:`tactile_rl.envs.hardware_world`) and counted (``windows_lost``).
- **Counters per episode**: every counter of the serial link and of the MEMS stream
  (:meth:`FingerHardwareEnv.counter_names`), as the change over the episode, in the
  episode's ``metrics.csv`` row and in the run log ``hardware.log`` (with every warning the
  codecs log: each timeout, retry, discarded or lost datagram, repaired window).
- **A clean stop on an unrecoverable fault** (a lost port, a controller error reply such as
  ``Overtemperature``, a timeout or garbage reply repeated ``max_attempts`` times, a failing
  MEMS link (more than ``max_invalid_windows`` of the last ``recent_windows`` windows lost,
  see :class:`~tactile_rl.envs.hardware.mems_udp.WindowPolicy`, or no datagram for a window's
  timeout;
  both links silent is :class:`~tactile_rl.envs.hardware.env.LinksDownError`), Ctrl-C): the motors
  get
  ``DI``, the episode in progress
  is dropped, ``last.pt`` stays at the last completed episode (written after every episode,
  atomically), the fault and the dropped episode's counters go to ``hardware-faults.csv`` and
  the log, and :class:`HardwareStopError` says what happened. The command line turns it into
  a message with the exact command that resumes the run
  (:func:`tactile_rl.trainers.run.resume_command`).
"""

from __future__ import annotations

import csv
import logging
import time
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from pathlib import Path
from typing import Any

from tactile_rl.agent import EpisodeResult
from tactile_rl.envs.hardware.calibration import (
    CalibrationError,
    EncoderCalibration,
    calibrate_encoders,
)
from tactile_rl.envs.hardware.env import FingerHardwareEnv
from tactile_rl.envs.hardware.mems_udp import MemsWindowError
from tactile_rl.envs.hardware.motion import MotionError, RetryPolicy, SerialMotionController
from tactile_rl.envs.hardware.transport import SerialTransport, TransportError
from tactile_rl.envs.hardware_world import HardwareFingerWorld, HardwareLink
from tactile_rl.trainers.run import resume_hint
from tactile_rl.trainers.run_loop import Callback, Run

LOG = logging.getLogger(__name__)
HARDWARE_FAULTS: tuple[type[BaseException], ...] = (MotionError, TransportError,
                                                    MemsWindowError)
"""The unrecoverable faults the codecs raise (the recoverable ones never leave them)."""
STOPS: tuple[type[BaseException], ...] = (*HARDWARE_FAULTS, KeyboardInterrupt)
"""What stops a finger-hw run cleanly (:meth:`HardwareMonitor.episode`)."""
SETUP_FAULTS: tuple[type[BaseException], ...] = (*HARDWARE_FAULTS, CalibrationError)
"""What can fail before the first episode: connecting, and measuring the calibration."""
ENCODER_CALIBRATION_FILE = "calibration.json"
LOG_FILE = "hardware.log"
FAULTS_FILE = "hardware-faults.csv"
EXIT_FAULT = 1
REMEDIES: dict[str, str | None] = {
    "OvertemperatureError": "Let the motors cool down",
    "PortLostError": "Reconnect the serial adapter (or restart the emulator)",
    "MotionTimeoutError": "Check the controllers' cable, power and baud rate",
    "GarbageReplyError": "Check the baud rate and that nothing else uses the port",
    "MemsWindowError": "Check the MEMS sensor's UDP stream (cable, --udp address)",
    "MemsLinkError": "Check the MEMS sensor's UDP stream (cable, --udp address, --chid-map)",
    "LinksDownError": "Restart the emulator (or check the finger's power and both cables)",
    "KeyboardInterrupt": None,  # Ctrl-C: nothing to mend first
}
"""What the message asks for before resuming, by fault."""


def counter_columns() -> list[str]:
    """The hardware counters a ``finger-hw`` run adds to each ``metrics.csv`` row: the env's
    and the world's ``windows_lost``."""
    return [*FingerHardwareEnv.counter_names(), "windows_lost"]


def setup_fault_message(error: BaseException) -> str:
    """What a fault before the first episode (connecting, calibrating) did, in one message."""
    if isinstance(error, CalibrationError):
        return f"{error} Fix the cause and run the same command again."
    return (f"{type(error).__name__}: {error}. No session was opened (nothing was sent to the "
            f"motors); fix the cause and run the same command again.")


class HardwareStopError(RuntimeError):
    """A finger-hw run stopped on an unrecoverable fault (or Ctrl-C), cleanly.

    Attributes:
        what: the fault, ``ErrorName: message``.
        episode: the episode that was running (dropped).
        checkpoint_episode: the episode ``last.pt`` holds (None: no episode was completed).
        disable_failures: what failed sending ``DI`` (empty: both motors disabled).
        interrupted: Ctrl-C rather than a fault.
    """

    def __init__(self, what: str, episode: int, run_dir: Path, checkpoint_episode: int | None,
                 disable_failures: list[str], interrupted: bool = False) -> None:
        self.what, self.episode, self.run_dir = what, episode, run_dir
        self.checkpoint_episode = checkpoint_episode
        self.disable_failures = disable_failures
        self.interrupted = interrupted
        super().__init__(self.describe())

    @property
    def motors_disabled(self) -> bool:
        return not self.disable_failures

    @property
    def remedy(self) -> str | None:
        """What to do before resuming (None: nothing, after Ctrl-C)."""
        name = self.what.partition(":")[0]
        return REMEDIES.get(name, "Fix the cause")

    def describe(self, resume: str | None = None) -> str:
        """The message: what happened, the motors, the checkpoint and how to go on."""
        if self.interrupted:
            lines = [f"interrupted (Ctrl-C) in episode {self.episode}; the episode is dropped."]
        else:
            lines = [f"hardware fault in episode {self.episode}: {self.what}",
                     f"The episode is dropped (its counters: {self.run_dir / FAULTS_FILE}, "
                     f"the log: {self.run_dir / LOG_FILE})."]
        if self.motors_disabled:
            lines.append("Both motors were disabled (DI).")
        else:
            lines.append("DI could NOT be confirmed (" + "; ".join(self.disable_failures)
                         + "): the motors may still be powered; switch off their supply.")
        lines += resume_hint(self.run_dir, self.checkpoint_episode, self.remedy, resume)
        return "\n".join(lines)


def encoder_calibration_for(link: HardwareLink, run_dir: Path | None) -> EncoderCalibration:
    """The run's encoder calibration (the module doc's rule; ``link.calibration`` is the
    ``--calibration`` file's path)."""
    if link.calibration:
        return EncoderCalibration.load(link.calibration)
    if run_dir is None:
        raise ValueError("--env finger-hw needs --calibration FILE (from `tactile-rl "
                         "calibrate`) when no run folder can hold a measured one")
    path = run_dir / ENCODER_CALIBRATION_FILE
    if path.exists():
        return EncoderCalibration.load(path)
    LOG.info("no --calibration: measuring it (both motors to their limits), saved to %s", path)
    controller = SerialMotionController(
        SerialTransport(link.serial, baudrate=link.baudrate, timeout_s=link.reply_timeout_s),
        retry=RetryPolicy(link.reply_timeout_s, link.max_attempts))
    try:
        encoder_calibration = calibrate_encoders(controller)
    finally:
        controller.close()
    run_dir.mkdir(parents=True, exist_ok=True)
    encoder_calibration.save(path)
    return encoder_calibration


@contextmanager
def run_log(run_dir: Path) -> Iterator[Path]:
    """Send the hardware's log (the codecs', the env's and this module's messages, INFO and
    up) to ``run_dir/hardware.log`` rather than to stderr, for the ``with`` block."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / LOG_FILE
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    loggers = (logging.getLogger("tactile_rl.envs"), LOG)
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)
    try:
        yield path
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.removeHandler(handler)
            logger.setLevel(level)
        handler.close()


class HardwareMonitor:
    """The per-episode counters and the clean stop of one finger-hw run: use
    :meth:`episode` around each episode and :meth:`close` at the end.

    Args:
        world: the connected world.
        run_dir: the run folder (faults file, ``last.pt``).
        checkpoint_episode: the episode ``last.pt`` holds now (None: none yet).
    """

    def __init__(self, world: HardwareFingerWorld, run_dir: Path,
                 checkpoint_episode: int | None) -> None:
        self.world, self.run_dir = world, run_dir
        self.checkpoint_episode = checkpoint_episode
        self.columns = counter_columns()
        self.last_counters: dict[str, int] = {}
        LOG.info("run %s, %s", run_dir, world.finger_env.encoder_calibration)

    def close(self) -> None:
        """Close the world: DI, the port and the socket released."""
        self.world.close()
        LOG.info("session closed: DI sent, port and socket released (DI errors above, if any)")

    def _counters(self) -> dict[str, int]:
        metrics = self.world.hardware_metrics
        return {name: int(metrics.get(name, 0)) for name in self.columns}

    @contextmanager
    def episode(self, number: int) -> Iterator[None]:
        """Run episode ``number`` (1-based) under the fault rule; afterwards
        :attr:`last_counters` holds its counters."""
        before = self._counters()
        try:
            yield
        except STOPS as error:
            counters = self._delta(before)
            interrupted = isinstance(error, KeyboardInterrupt)
            what = "KeyboardInterrupt" if interrupted else f"{type(error).__name__}: {error}"
            failures = self.world.disable_motors(error)
            LOG.error("episode %d stopped by %s; DI %s; counters of the dropped episode: %s",
                      number, what, "failed: " + "; ".join(failures) if failures else "sent",
                      _nonzero(counters))
            self._record_fault(number, what, not failures, counters)
            raise HardwareStopError(what, number, self.run_dir, self.checkpoint_episode,
                                     failures, interrupted) from error
        self.last_counters = self._delta(before)
        LOG.info("episode %d: %s", number, _nonzero(self.last_counters))

    def checkpointed(self, episode: int) -> None:
        """``last.pt`` now holds ``episode``."""
        self.checkpoint_episode = episode

    def _delta(self, before: dict[str, int]) -> dict[str, int]:
        now = self._counters()
        return {name: now[name] - before[name] for name in self.columns}

    def _record_fault(self, episode: int, what: str, disabled: bool,
                      counters: dict[str, int]) -> None:
        path = self.run_dir / FAULTS_FILE
        fields = ["time", "episode", "fault", "motors_disabled", "checkpoint_episode",
                  *self.columns]
        new = not path.exists()
        with path.open("a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=fields)
            if new:
                writer.writeheader()
            writer.writerow({"time": time.strftime("%Y-%m-%dT%H:%M:%S"), "episode": episode,
                             "fault": what, "motors_disabled": disabled,
                             "checkpoint_episode": (-1 if self.checkpoint_episode is None
                                                    else self.checkpoint_episode),
                             **counters})


def _nonzero(counters: dict[str, int]) -> str:
    return " ".join(f"{k}={v}" for k, v in counters.items() if v) or "no counts"


class HardwareCallback(Callback):
    """The real finger's part of a run (:mod:`tactile_rl.trainers.run_loop`): the run log from
    the calibration on, the fault rule and counters around every episode (its counter
    columns in ``metrics.csv``), ``last.pt`` after every episode, and the motors disabled and
    the links released however the run ends."""

    fields = tuple(counter_columns())
    checkpoint_every_episode = True

    def __init__(self) -> None:
        self.monitor: HardwareMonitor | None = None

    def setup(self, run_dir: Path | None) -> AbstractContextManager[Any]:
        return run_log(run_dir) if run_dir is not None else nullcontext()

    def on_start(self, run: Run) -> None:
        assert isinstance(run.world, HardwareFingerWorld) and run.folder is not None
        self.monitor = HardwareMonitor(run.world, run.folder.path, run.checkpointed)

    def around_episode(self, run: Run, episode: int) -> AbstractContextManager[Any]:
        assert self.monitor is not None
        return self.monitor.episode(episode)

    def on_episode(self, run: Run, result: EpisodeResult, row: dict[str, Any]) -> None:
        assert self.monitor is not None
        row.update(self.monitor.last_counters)

    def on_checkpoint(self, run: Run, episode: int) -> None:
        assert self.monitor is not None
        self.monitor.checkpointed(episode)

    def close(self, run: Run | None) -> None:
        if self.monitor is not None:
            self.monitor.close()
