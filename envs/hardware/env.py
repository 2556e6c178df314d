"""``FingerHardwareEnv``: the real finger (or its emulator) as a TorchRL environment.

The keys and specs are those of :class:`~tactile_rl.envs.finger.env.SimulatedFingerEnv`: ``state``
(0..35), ``encoders`` [2] in [0, 1], ``mems`` [16, 125] float64 (mV), ``reward`` [1] (0), the
positioning's samples before the reset's window under ``positioning_key`` when it is set, and
``done``/``terminated``/``truncated`` [1] (False), plus ``window_valid`` [1] (bool): False
when the step's MEMS window lost more than the repair rule allows (its ``mems`` then holds
NaN where samples are missing; the primitive was executed and ``state``/``encoders`` are
real). Only the layer below differs: a
:class:`~tactile_rl.envs.hardware.motion.SerialMotionController` and a
:class:`~tactile_rl.envs.hardware.mems_udp.MemsUdpReceiver`; this module never handles bytes.

A primitive (docs/design.md#motion-protocol): set the current limits (only when they changed),
command each moving motor to a goal ``far_fraction`` of its calibrated span past the limit in the
primitive's direction (a holding motor to its last position), record the 125 MEMS samples
that follow the last one received before the command (the step's time span, 0.329 s on the
sensor's clock), then read ``POS`` of both and hold them there. Reset: the same with goals at
uniformly drawn encoder positions (MCP 0.1-0.9, PDIP 0.1-0.5) over 250 samples; its ``mems``
is the last 125 (the whole record: :attr:`FingerHardwareEnv.last_positioning`).

Faults: recoverable ones (a timeout, a garbage reply, a lost, duplicated or reordered
datagram, a repairable window, a lost window) are handled by the codecs' documented rules
and counted in :attr:`FingerHardwareEnv.hardware_metrics`. Anything else (an error reply, a
repeated timeout, a lost port, a failing MEMS link by the receiver's link rule or no datagram
for a whole window, Ctrl-C) disables both motors
(``DI``), is counted and logged, and is raised again unchanged (``fault_error`` and
``disable_failures`` tell what it was and whether ``DI`` got through). ``close`` disables them
too. When the MEMS stream falls silent the controllers are asked ``POS`` at once: if they do
not answer either, the fault is :class:`LinksDownError` (both links, the stream first), not a
sensor fault.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any, NoReturn, cast

import numpy as np
import torch
from numpy.typing import NDArray
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite
from torchrl.envs import EnvBase

from tactile_rl.envs.finger.env import set_finger_specs
from tactile_rl.envs.finger.simulation import PRIMITIVES, WINDOW_SAMPLES
from tactile_rl.envs.hardware.calibration import EncoderCalibration
from tactile_rl.envs.hardware.link import WINDOW_TIMEOUT_S
from tactile_rl.envs.hardware.mems_udp import (
    SINGLE_ENDED_CHIDS,
    MemsCounters,
    MemsLinkError,
    MemsUdpReceiver,
    WindowPolicy,
)
from tactile_rl.envs.hardware.motion import (
    MCP_NODE,
    PDIP_NODE,
    GarbageReplyError,
    MotionCounters,
    MotionError,
    MotionTimeoutError,
    RetryPolicy,
    SerialMotionController,
)
from tactile_rl.envs.hardware.transport import (
    DEFAULT_UDP_HOST,
    DEFAULT_UDP_PORT,
    PortLostError,
    SerialTransport,
    TransportError,
    UdpTransport,
)

LOG = logging.getLogger(__name__)
NODES = (MCP_NODE, PDIP_NODE)


class LinksDownError(TransportError):
    """Both links failed: the MEMS stream fell silent and the controllers did not answer."""


def _mcp_start() -> tuple[float, float]:
    return (0.1, 0.9)


def _pdip_start() -> tuple[float, float]:
    return (0.1, 0.5)


@dataclass(frozen=True)
class HardwareConfig:
    """How the hardware env drives the finger."""

    n_bins: int = 6
    """Bins per encoder in the RL state (6 x 6 = 36)."""
    mcp_start: tuple[float, float] = field(default_factory=_mcp_start)
    """Range of the normalised MCP position drawn at reset."""
    pdip_start: tuple[float, float] = field(default_factory=_pdip_start)
    """Range of the normalised PDIP position drawn at reset."""
    window_samples: int = WINDOW_SAMPLES
    """MEMS samples per primitive (125 at 380 Hz = 0.329 s)."""
    positioning_samples: int = 2 * WINDOW_SAMPLES
    """MEMS samples the reset's positioning lasts."""
    mcp_current_ma: tuple[int, int] = (300, 400)
    """MCP (continuous, peak) current limits: the torque limit."""
    pdip_current_ma: tuple[int, int] = (800, 1200)
    """PDIP (continuous, peak) current limits: the tendon tension limit."""
    velocity_rpm: int = 3000
    """``V`` sent to both motors when the session opens."""
    far_fraction: float = 0.5
    """A moving motor's goal lies this fraction of its span past the limit."""
    window_timeout_s: float = WINDOW_TIMEOUT_S
    """Wall time allowed beyond a window's nominal span before it is assembled as is."""
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    """The serial timeout and retry rule."""
    window_policy: WindowPolicy = field(default_factory=WindowPolicy)
    """The missing-sample and link rules of the receiver that
    :meth:`FingerHardwareEnv.connect` builds (a receiver passed in directly keeps its own)."""
    chids: tuple[int, ...] = SINGLE_ENDED_CHIDS
    """The ADS1258 CHID of each MEMS channel for the receiver :meth:`FingerHardwareEnv.connect`
    builds (default: the single-ended inputs AIN0..AIN15, 0x08..0x17)."""

    def __post_init__(self) -> None:
        for name in ("mcp_start", "pdip_start"):
            low, high = getattr(self, name)
            if not 0.0 <= low <= high <= 1.0:
                raise ValueError(f"{name} must satisfy 0 <= low <= high <= 1, got {(low, high)}")
        if self.window_samples < 1 or self.positioning_samples < self.window_samples:
            raise ValueError("need window_samples >= 1 and positioning_samples >= "
                             "window_samples")
        if self.far_fraction <= 0:
            raise ValueError(f"far_fraction must be > 0, got {self.far_fraction}")


class FingerHardwareEnv(EnvBase):
    """The tendon-driven finger over its serial controllers and its UDP MEMS stream.

    Args:
        controller: the motion codec (it owns its serial transport).
        receiver: the MEMS codec (it owns its UDP transport).
        encoder_calibration: the encoders' counts at normalised 0 and 1.
        config: how primitives and resets are driven.
        seed: seed of the reset positions.
        positioning_key: where a reset writes the positioning's samples before its window
            (as :class:`~tactile_rl.envs.finger.env.SimulatedFingerEnv`'s); None: it does not.
        device: TorchRL device.
    """

    batch_locked = True

    def __init__(self, controller: SerialMotionController, receiver: MemsUdpReceiver,
                 encoder_calibration: EncoderCalibration, config: HardwareConfig | None = None, *,
                 seed: int | None = None, positioning_key: str | None = None,
                 device: str | torch.device = "cpu") -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self.config = config if config is not None else HardwareConfig()
        self.positioning_key = positioning_key
        self.controller = controller
        self.receiver = receiver
        self.encoder_calibration = encoder_calibration
        self.generator = torch.Generator()
        self.generator.manual_seed(0 if seed is None else int(seed))
        self._session_open = False
        self._ever_enabled = False
        self._limits_sent: dict[int, tuple[int, int]] = {}
        self._last_counts: dict[int, int] = {}
        self._hw_closed = False
        self.faults: dict[str, int] = {}
        self.last_fault: str | None = None
        self.fault_error: BaseException | None = None
        """The exception of the last unrecoverable fault."""
        self.disable_failures: list[str] = []
        """What went wrong sending ``DI`` after that fault (empty: both motors disabled)."""
        self.last_window_repaired_samples = 0
        self.last_window_valid = True
        self.last_positioning: NDArray[np.float64] | None = None
        """[16, positioning_samples] (mV) the MEMS record of the last reset's positioning;
        its last ``window_samples`` are the reset's ``mems``."""
        self._make_spec()

    @classmethod
    def connect(cls, serial_url: str, encoder_calibration: EncoderCalibration | str, *,
                udp_host: str = DEFAULT_UDP_HOST, udp_port: int = DEFAULT_UDP_PORT,
                config: HardwareConfig | None = None, seed: int | None = None,
                baudrate: int = 9600, positioning_key: str | None = None
                ) -> FingerHardwareEnv:
        """Open the serial port and bind the UDP socket, then build the env
        (``encoder_calibration``: the calibration, or the path of its file)."""
        config = config if config is not None else HardwareConfig()
        if not isinstance(encoder_calibration, EncoderCalibration):
            encoder_calibration = EncoderCalibration.load(encoder_calibration)
        serial_port = SerialTransport(serial_url, baudrate=baudrate,
                                      timeout_s=config.retry.timeout_s)
        try:
            udp = UdpTransport(udp_host, udp_port)
        except BaseException:
            serial_port.close()
            raise
        controller = SerialMotionController(serial_port, retry=config.retry)
        receiver = MemsUdpReceiver(udp, policy=config.window_policy, chids=config.chids)
        return cls(controller, receiver, encoder_calibration, config, seed=seed,
                   positioning_key=positioning_key)

    def _make_spec(self) -> None:
        set_finger_specs(self, self.config.n_bins**2, self.config.window_samples)
        spec = cast(Composite, self.full_observation_spec).clone()
        spec["window_valid"] = Categorical(2, shape=(1,), dtype=torch.bool, device=self.device)
        self.observation_spec = spec

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.generator.manual_seed(int(seed))

    # ---- metrics ---------------------------------------------------------------------------
    @staticmethod
    def counter_names() -> tuple[str, ...]:
        """The keys of :attr:`hardware_metrics` other than the ``fault_*`` ones: the serial
        link's and the MEMS stream's counters (a run's metrics columns)."""
        return (*MotionCounters.names(), *MemsCounters().as_dict())

    @property
    def hardware_metrics(self) -> dict[str, int]:
        """Every counter of the serial link, the MEMS stream and the unrecoverable faults."""
        metrics = dict(self.controller.counters.as_dict())
        metrics.update(self.receiver.counters.as_dict())
        for name, count in self.faults.items():
            metrics[f"fault_{name}"] = count
        return metrics

    def _fail(self, error: BaseException) -> None:
        name = type(error).__name__
        self.faults[name] = self.faults.get(name, 0) + 1
        self.last_fault = f"{name}: {error}"
        self.fault_error = error
        LOG.error("hardware fault, disabling the motors: %s", self.last_fault)
        self._session_open = False  # a step now refuses to run; reset opens a new session
        self._limits_sent.clear()
        self.disable_failures = self.controller.disable_all()
        if self.disable_failures:
            LOG.error("DI failed on the way out: %s", "; ".join(self.disable_failures))

    # ---- driving ---------------------------------------------------------------------------
    def _open_session(self) -> None:
        c = self.config
        self.controller.open_session()
        for node, limits in ((MCP_NODE, c.mcp_current_ma), (PDIP_NODE, c.pdip_current_ma)):
            self._set_limits(node, limits)
            self.controller.set_velocity(node, c.velocity_rpm)
            self._ever_enabled = True
            self.controller.enable(node)
            self._last_counts[node] = self.controller.position(node)
        self._session_open = True

    def _set_limits(self, node: int, limits: tuple[int, int]) -> None:
        if self._limits_sent.get(node) != limits:
            self.controller.set_current_limits(node, *limits)
            self._limits_sent[node] = limits

    def _move(self, goals: dict[int, float | None],
              samples: int) -> tuple[list[int], NDArray[np.float64], bool]:
        """Drive to normalised goals (None: hold) for ``samples`` sensor samples; returns the
        encoders, the window and whether it is valid."""
        c = self.config
        try:
            start = self.receiver.next_slot(c.window_timeout_s)
        except MemsLinkError as silent:
            fault = self._links_down(silent)
            if fault is silent:
                raise
            raise fault from silent
        commanded_s = time.monotonic()
        for node, limits in ((MCP_NODE, c.mcp_current_ma), (PDIP_NODE, c.pdip_current_ma)):
            self._set_limits(node, limits)
        for node in NODES:
            goal = goals[node]
            goal_counts = (self._last_counts[node] if goal is None
                           else self.encoder_calibration.counts(node, goal))
            self.controller.move_absolute(node, goal_counts)
        nominal_s = samples / self.receiver.sample_rate_hz
        waited_s = nominal_s + c.window_timeout_s
        arrived = self.receiver.wait_for_slot(start + samples - 1, waited_s)
        last = self.receiver.last_accepted_s
        if not arrived and (last is None or last < commanded_s):
            raise self._links_down(self.receiver.silence_error(waited_s))
        self.receiver.poll(0.0)  # late (reordered) datagrams of the window
        window = self.receiver.window(start, samples)
        counts = [self.controller.position(node) for node in NODES]
        for node, value in zip(NODES, counts, strict=True):
            self.controller.move_absolute(node, value)  # hold: nothing moves unsupervised
            self._last_counts[node] = value
        self.last_window_repaired_samples = window.missing_samples if window.valid else 0
        self.last_window_valid = window.valid
        return counts, window.values_mv, window.valid

    SILENCE_PROBE_S = 0.3
    """How long the MEMS stream is listened to after a serial link failure."""

    def _raise_fault(self, error: BaseException) -> NoReturn:
        """Disable the motors (:meth:`_fail`) and raise the fault: ``error`` itself, or a
        :class:`LinksDownError` when the serial link failed and the MEMS stream is silent too."""
        fault = error
        if isinstance(error, (PortLostError, MotionTimeoutError, GarbageReplyError)):
            before = self.receiver.last_accepted_s
            deadline = time.monotonic() + self.SILENCE_PROBE_S
            while (self.receiver.last_accepted_s == before
                   and (remaining := deadline - time.monotonic()) > 0):
                self.receiver.poll(min(remaining, 0.05))
            if self.receiver.last_accepted_s == before:
                fault = LinksDownError(
                    f"both links failed, the controllers first ({type(error).__name__}: "
                    f"{error}), then the MEMS stream (no datagram accepted within "
                    f"{self.SILENCE_PROBE_S:g} s on {self.receiver.transport.address}): is the "
                    f"emulator running, or the finger's power and both cables connected?")
        self._fail(fault)
        if fault is error:
            raise error
        raise fault from error

    def _links_down(self, silent: MemsLinkError) -> BaseException:
        """``silent`` if the controllers still answer ``POS``, else :class:`LinksDownError`."""
        try:
            self.controller.position(MCP_NODE)
        except (MotionError, PortLostError) as serial_error:
            return LinksDownError(
                f"both links failed, the MEMS stream first ({silent}), then the controllers "
                f"({type(serial_error).__name__}: {serial_error}): is the emulator running, "
                f"or the finger's power and both cables connected?")
        return silent

    def _observation(self, counts: list[int], mems: Any,
                     valid: bool) -> dict[str, torch.Tensor]:
        encoders = [self.encoder_calibration.normalise(node, value)
                    for node, value in zip(NODES, counts, strict=True)]
        n = self.config.n_bins
        bins = [min(int(e * n), n - 1) for e in encoders]
        flag = torch.zeros(1, dtype=torch.bool, device=self.device)
        return {
            "state": torch.tensor(bins[0] * n + bins[1], dtype=torch.long, device=self.device),
            "encoders": torch.tensor(encoders, dtype=torch.float32, device=self.device),
            "mems": torch.as_tensor(mems, dtype=torch.float64, device=self.device),
            "window_valid": torch.tensor([valid], dtype=torch.bool, device=self.device),
            "done": flag, "terminated": flag.clone(), "truncated": flag.clone(),
        }

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        c = self.config
        try:
            if not self._session_open:
                self._open_session()
            draws = torch.rand(2, generator=self.generator, dtype=torch.float64).tolist()
            goals: dict[int, float | None] = {
                MCP_NODE: c.mcp_start[0] + draws[0] * (c.mcp_start[1] - c.mcp_start[0]),
                PDIP_NODE: c.pdip_start[0] + draws[1] * (c.pdip_start[1] - c.pdip_start[0])}
            counts, mems, valid = self._move(goals, c.positioning_samples)
        except BaseException as error:
            self._raise_fault(error)
        self.last_positioning = mems
        tail = mems[:, -c.window_samples:]
        out = self._observation(counts, tail, valid)  # the whole positioning's validity
        if self.positioning_key is not None:
            out[self.positioning_key] = torch.as_tensor(mems[:, :-c.window_samples],
                                                        dtype=torch.float64, device=self.device)
        return TensorDict(out, batch_size=(), device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = int(tensordict.get("action").item())
        try:
            if not 0 <= action < len(PRIMITIVES):
                raise ValueError(f"action must be in [0, {len(PRIMITIVES)}), got {action}")
            if not self._session_open:
                raise RuntimeError("no open hardware session (step before reset, or after a "
                                   f"fault: {self.last_fault}); call reset() first")
            far = self.config.far_fraction
            goals: dict[int, float | None] = {
                node: None if direction == 0 else (1.0 + far if direction > 0 else -far)
                for node, direction in zip(NODES, PRIMITIVES[action], strict=True)}
            counts, mems, valid = self._move(goals, self.config.window_samples)
        except BaseException as error:
            self._raise_fault(error)
        out = self._observation(counts, mems, valid)
        out["reward"] = torch.zeros(1, dtype=torch.float32, device=self.device)
        return TensorDict(out, batch_size=(), device=self.device)

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Disable both motors, then release the port and the socket."""
        if not self._hw_closed:
            self._hw_closed = True
            if self._ever_enabled:  # an env that never sent EN has nothing to disable
                failures = self.controller.disable_all()
                if failures:
                    LOG.error("DI failed on close: %s", "; ".join(failures))
            self.controller.close()
            self.receiver.close()
        super().close(raise_if_closed=False)
