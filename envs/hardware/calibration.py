"""Encoder calibration: counts <-> normalised [0, 1] per motor, a JSON file, and the routine
that measures it by driving both motors to their limits (``tactile-rl calibrate``).

Normalised 0 is the MCP fully extended and the PDIP tendon released; 1 is fully flexed and
pulled. The counts at 0 and at 1 are stored, so a motor whose counts fall while it flexes is
calibrated like any other.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from tactile_rl.envs.hardware.motion import MCP_NODE, PDIP_NODE, MotionError, SerialMotionController
from tactile_rl.envs.hardware.transport import TransportError

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class EncoderCalibration:
    """Counts of each motor at normalised 0 and 1."""

    mcp_counts_at_0: int
    mcp_counts_at_1: int
    pdip_counts_at_0: int
    pdip_counts_at_1: int

    def __post_init__(self) -> None:
        if self.mcp_counts_at_0 == self.mcp_counts_at_1:
            raise ValueError("MCP calibration spans 0 counts: the motor did not move; "
                             "check power and current limits, then calibrate again")
        if self.pdip_counts_at_0 == self.pdip_counts_at_1:
            raise ValueError("PDIP calibration spans 0 counts: the motor did not move; "
                             "check power, tendon and current limits, then calibrate again")

    def _ends(self, node: int) -> tuple[int, int]:
        if node == MCP_NODE:
            return self.mcp_counts_at_0, self.mcp_counts_at_1
        if node == PDIP_NODE:
            return self.pdip_counts_at_0, self.pdip_counts_at_1
        raise ValueError(f"node must be {MCP_NODE} (MCP) or {PDIP_NODE} (PDIP), got {node}")

    def normalise(self, node: int, counts: int) -> float:
        """Counts -> [0, 1] (clipped)."""
        at_0, at_1 = self._ends(node)
        return min(max((counts - at_0) / (at_1 - at_0), 0.0), 1.0)

    def counts(self, node: int, normalised: float) -> int:
        """[0, 1] (or beyond, for a goal past a limit) -> counts."""
        at_0, at_1 = self._ends(node)
        return round(at_0 + normalised * (at_1 - at_0))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> EncoderCalibration:
        """Read a calibration file written by :meth:`save` or ``tactile-rl calibrate``."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"calibration file {path} does not exist; measure it with "
                                    f"`tactile-rl calibrate --serial PORT --output {path}`")
        try:
            data = json.loads(path.read_text())
            return cls(**{k: int(data[k]) for k in asdict(_EXAMPLE)})
        except (KeyError, TypeError, ValueError, json.JSONDecodeError) as error:
            raise ValueError(f"calibration file {path} is not valid ({error}); it needs the "
                             f"integer fields {', '.join(asdict(_EXAMPLE))}") from error


_EXAMPLE = EncoderCalibration(0, 1, 0, 1)


@dataclass(frozen=True)
class CalibrationSettings:
    """How the limits are found."""

    travel_counts: int = 1_000_000
    """How far past any limit the goal is set (the motors stop at their limits)."""
    mcp_current_ma: tuple[int, int] = (300, 400)
    """MCP (continuous, peak) current limits while calibrating."""
    pdip_current_ma: tuple[int, int] = (800, 1200)
    """PDIP (continuous, peak) current limits while calibrating."""
    settle_s: float = 0.5
    """A limit is reached when neither encoder moved more than ``tolerance_counts`` for this
    long."""
    tolerance_counts: int = 3
    poll_s: float = 0.05
    timeout_s: float = 60.0
    """Give up (motors disabled) when a limit is not reached within this long."""


class CalibrationError(RuntimeError):
    """The calibration stopped: at which stage, on what, and whether ``DI`` got through.

    Attributes:
        stage: what the routine was doing.
        error: the fault.
        disable_failures: what failed sending ``DI`` (empty: both motors disabled).
        enabled: whether any motor had been sent ``EN``.
    """

    def __init__(self, stage: str, error: BaseException, disable_failures: list[str],
                 enabled: bool) -> None:
        self.stage, self.error = stage, error
        self.disable_failures, self.enabled = disable_failures, enabled
        if not disable_failures:
            motors = ("Both motors were sent DI." if enabled else
                      "No motor had been enabled (DI was sent anyway).")
        else:
            nodes = ", ".join(failure.partition(":")[0] for failure in disable_failures)
            first = disable_failures[0].partition(": ")[2]
            motors = (f"DI could NOT be confirmed on {nodes} ({first})"
                      + (": the motors may still be powered; switch off their supply."
                         if enabled else "; no motor had been enabled."))
        super().__init__(f"calibration stopped while {stage}: {type(error).__name__}: {error}. "
                         f"{motors}")


def _settle(controller: SerialMotionController, settings: CalibrationSettings) -> tuple[int, int]:
    start = time.monotonic()
    last = (controller.position(MCP_NODE), controller.position(PDIP_NODE))
    still_since = time.monotonic()
    while True:
        time.sleep(settings.poll_s)
        now = (controller.position(MCP_NODE), controller.position(PDIP_NODE))
        if max(abs(a - b) for a, b in zip(now, last, strict=True)) > settings.tolerance_counts:
            last, still_since = now, time.monotonic()
        elif time.monotonic() - still_since >= settings.settle_s:
            return now
        if time.monotonic() - start > settings.timeout_s:
            raise TimeoutError(f"the motors did not come to rest within {settings.timeout_s} s "
                               f"(last POS {now}); check for a jammed tendon")


def calibrate_encoders(controller: SerialMotionController,
                       settings: CalibrationSettings | None = None) -> EncoderCalibration:
    """Drive both motors to their extended/released limits, then flexed/pulled, and return
    the counts found. The motors are disabled at the end and on any error.

    Raises:
        CalibrationError: what failed, at which stage, and whether DI got through.

    It assumes counts grow toward flexion and pull; a motor wired the other way gives a
    calibration with ``at_1 < at_0``, which works the same.
    """
    s = settings if settings is not None else CalibrationSettings()
    stage = "opening the session (ANSW2, then POS of each node)"
    enabled = False
    try:
        controller.open_session()
        stage = "setting the current limits and enabling the motors"
        for node, limits in ((MCP_NODE, s.mcp_current_ma), (PDIP_NODE, s.pdip_current_ma)):
            controller.set_current_limits(node, *limits)
            enabled = True  # from the first EN sent on, a motor may be powered
            controller.enable(node)
        ends = []
        for sign in (-1, 1):
            stage = f"driving both motors to limit {0 if sign < 0 else 1}"
            for node in (MCP_NODE, PDIP_NODE):
                here = controller.position(node)
                controller.move_absolute(node, here + sign * s.travel_counts)
            ends.append(_settle(controller, s))
            LOG.info("limit %s reached at POS %s", "0" if sign < 0 else "1", ends[-1])
        stage = "holding at limit 1"
        for node, counts in zip((MCP_NODE, PDIP_NODE), ends[1], strict=True):
            controller.move_absolute(node, counts)
        stage = "checking the spans measured"
        result = EncoderCalibration(ends[0][0], ends[1][0], ends[0][1], ends[1][1])
    except (MotionError, TransportError, TimeoutError, ValueError) as error:
        raise CalibrationError(stage, error, controller.disable_all(), enabled) from error
    except BaseException:
        controller.disable_all()
        raise
    failures = controller.disable_all()
    if failures:
        raise CalibrationError("disabling the motors at the end", RuntimeError("DI failed"),
                               failures, enabled)
    return result
