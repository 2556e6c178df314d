"""``FingerEmulator``: the simulated finger behind the real finger's two wire protocols.

It runs :class:`~tactile_rl.envs.finger.simulation.FingerSimulation` in ticks of
``scans_per_datagram`` samples (5 scans = 13 ms), paced at ``speed`` x real time, and

- answers the controller protocol (:mod:`tactile_rl.envs.hardware.motion`) on a pseudo-terminal
  (``os.openpty``; the slave's path is :attr:`FingerEmulator.serial_path`, and
  ``serial_link`` makes a symlink to it);
- sends each tick's 16 channels as one ``MEMS`` datagram (:mod:`tactile_rl.envs.hardware.mems_udp`)
to
  ``udp_target``;
- injects the faults of a :class:`~tactile_rl.envs.hardware.faults.FaultSpec` (at rates, or
scheduled
  at a command number) and counts them.

The motor model, per tick of ``dt`` (the simulated finger's primitive semantics,
docs/design.md#finger-primitives):

- node 1 (MCP, a position servo): its servo target moves toward the ``LA`` goal at
  ``mcp_step_rad / 0.329 s``; ``M`` first clips the target to the angle +-``anti_windup_rad``.
- node 2 (PDIP, the tendon): the tension changes by ``pdip_gain_n_per_s`` x (goal - encoder),
  clipped to +-``tension_step_n / 0.329 s`` and to [0, ``LPC`` x ``newton_per_ma``]: a far
  goal pulls (or releases) 5 N per 0.33 s until the current limit stalls it.
- a disabled motor holds no torque: the MCP target follows the angle, the tension drops to 0.

Encoders in counts: ``offset + normalised * span`` per node (the calibration finds them).
``OST`` bits: 0 enabled, 1 overtemperature.

The controller protocol as the Faulhaber manual states it (not as this project's driver
expects it): spaces are ignored and case does not matter; a query always answers its value;
a setting command answers ``OK`` only in ``ANSW2`` mode and nothing after ``ANSW0``/``ANSW1``
(the emulator starts in ``ANSW0``; ``ANSW`` itself answers by the mode it sets). A failed
command answers one of the manual's lines in every mode: ``Unknown command``, ``Invalid
parameter``, ``Command not available`` (``M`` to a disabled drive) and ``Overtemperature -
drive disabled``. The MEMS datagrams carry the ADS1258's own channel IDs, by default the
single-ended inputs 0x08..0x17 (``chids``: another wiring, e.g. to check a receiver's map).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import select
import threading
import time
import tty
from dataclasses import dataclass, field

import numpy as np

from tactile_rl.envs.finger.simulation import WINDOW_SAMPLES, FingerConfig, FingerSimulation
from tactile_rl.envs.hardware.faults import (
    DATAGRAM_FAULTS,
    DatagramFaultInjector,
    FaultSpec,
    InjectedFaults,
)
from tactile_rl.envs.hardware.mems_udp import (
    SAMPLE_RATE_HZ,
    SINGLE_ENDED_CHIDS,
    encode_datagram,
    mv_to_counts,
)
from tactile_rl.envs.hardware.motion import MCP_NODE, PDIP_NODE
from tactile_rl.envs.hardware.transport import DEFAULT_UDP_HOST, DEFAULT_UDP_PORT, UdpTransport

LOG = logging.getLogger(__name__)
PRIMITIVE_S = WINDOW_SAMPLES / SAMPLE_RATE_HZ
_LINE = re.compile(rb"^(\d*)([A-Z]+)(-?\d+)?$")
_NEEDS_VALUE = {"LA", "LCC", "LPC", "V", "ANSW"}
_NO_VALUE = {"EN", "DI", "M", "POS", "GRC", "TEM", "OST"}
_QUERIES = {"POS", "GRC", "TEM", "OST"}
UNKNOWN = b"Unknown command\r\n"
INVALID = b"Invalid parameter\r\n"
NOT_AVAILABLE = b"Command not available\r\n"
OVERTEMPERATURE = b"Overtemperature - drive disabled\r\n"
OK = b"OK\r\n"
CONFIRM_ALL = 2
"""``ANSW2``: the mode in which setting commands answer ``OK``."""


@dataclass(frozen=True)
class EmulatorConfig:
    """The emulated platform."""

    finger: FingerConfig = field(default_factory=FingerConfig)
    """The simulated finger (its surface included)."""
    seed: int = 0
    """Seed of the simulation and of the fault draws."""
    speed: float = 1.0
    """Simulated seconds per wall-clock second (1: real time)."""
    scans_per_datagram: int = 5
    """Scans in one datagram (one tick of the physics, 13 ms; 125 is a multiple, so a
    window ends on a datagram). A tick costs ~0.5 ms, so 5 scans run up to ~25x real time,
    10 up to ~40x."""
    udp_target: tuple[str, int] = (DEFAULT_UDP_HOST, DEFAULT_UDP_PORT)
    """Where the datagrams go."""
    faults: FaultSpec = field(default_factory=FaultSpec)
    """Injected faults."""
    mcp_counts: tuple[int, int] = (1000, 20000)
    """MCP encoder (offset, span) in counts."""
    pdip_counts: tuple[int, int] = (-500, 30000)
    """PDIP encoder (offset, span) in counts."""
    pdip_gain_n_per_s: float = 150.0
    """Tension rate per unit of normalised PDIP position error."""
    newton_per_ma: float = 0.01
    """Tendon tension per mA of the PDIP current limit."""
    first_sequence: int = 0
    """Sequence number of the first datagram (a test can start near the u32 wrap)."""
    chids: tuple[int, ...] = SINGLE_ENDED_CHIDS
    """The CHID each channel's status byte carries (the ADS1258's single-ended inputs)."""

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ValueError(f"speed must be > 0, got {self.speed}")
        if not 1 <= self.scans_per_datagram <= 1000:
            raise ValueError(f"scans_per_datagram must be in [1, 1000], got "
                             f"{self.scans_per_datagram}")
        for name in ("mcp_counts", "pdip_counts"):
            if getattr(self, name)[1] == 0:
                raise ValueError(f"{name} span must be non-zero")
        if len(self.chids) != 16:
            raise ValueError(f"chids needs one CHID per channel (16), got {len(self.chids)}")


@dataclass
class _Motor:
    enabled: bool = False
    goal_counts: int = 0
    pending_goal: int = 0
    continuous_ma: int = 0
    peak_ma: int = 0
    rpm: int = 0


class FingerEmulator:
    """The emulated finger; :meth:`start` serves it in a thread, :meth:`stop` ends it.

    Args:
        config: the emulated platform.
        serial_link: a path to symlink to the pseudo-terminal (replaced if it is a symlink).
    """

    def __init__(self, config: EmulatorConfig | None = None, *,
                 serial_link: str | None = None) -> None:
        self.config = config if config is not None else EmulatorConfig()
        c = self.config
        self.simulation = FingerSimulation(c.finger, seed=c.seed)
        # Two generators: the datagram faults then depend only on the datagram's index, not on
        # how the serial commands interleave with the ticks.
        self.rng = np.random.default_rng([c.seed, 1])
        self.injected = InjectedFaults()
        self._datagram_faults = DatagramFaultInjector(c.faults, np.random.default_rng([c.seed, 2]),
                                                      self.injected)
        self._geometry = c.finger.geometry
        self.motors = {MCP_NODE: _Motor(), PDIP_NODE: _Motor()}
        self.answer_mode = 0
        self.overtemperature = False
        self.commands_seen = 0
        self.samples_sent = 0
        self.sequence = c.first_sequence
        self._encoders = self.simulation.true_encoders()
        for node in self.motors:
            self.motors[node].goal_counts = self.motors[node].pending_goal = self.counts(node)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation on the slave side
        self.serial_path = os.ttyname(self._slave)
        self.serial_link = serial_link
        if serial_link is not None:
            if os.path.islink(serial_link):
                os.unlink(serial_link)
            os.symlink(self.serial_path, serial_link)
        self.port_lost = False
        self.sensor_stopped = False
        self._udp = UdpTransport(DEFAULT_UDP_HOST, 0)
        self._udp_open = True
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.error: BaseException | None = None

    # ---- encoders and the motor model ------------------------------------------------------
    def _span(self, node: int) -> tuple[int, int]:
        return self.config.mcp_counts if node == MCP_NODE else self.config.pdip_counts

    def counts(self, node: int) -> int:
        """The encoder of ``node`` in counts."""
        offset, span = self._span(node)
        return round(offset + float(self._encoders[0 if node == MCP_NODE else 1]) * span)

    def _goal(self, node: int) -> float:
        offset, span = self._span(node)
        return (self.motors[node].goal_counts - offset) / span

    def tick(self) -> np.ndarray:
        """Advance the finger by one datagram's scans under the motor model; [16, scans] mV."""
        c = self.config
        n = c.scans_per_datagram
        dt_s = n / SAMPLE_RATE_HZ
        physics = self.simulation.physics
        lo, hi = self._geometry.mcp_range_rad
        mcp, pdip = self.motors[MCP_NODE], self.motors[PDIP_NODE]
        angle = physics.mcp_angle()
        if mcp.enabled and not self.overtemperature:
            goal_rad = lo + self._goal(MCP_NODE) * (hi - lo)
            rate = c.finger.mcp_step_rad / PRIMITIVE_S
            target = physics.mcp_target_rad + float(np.clip(goal_rad - physics.mcp_target_rad,
                                                            -rate * dt_s, rate * dt_s))
        else:
            target = angle
        if pdip.enabled and not self.overtemperature:
            rate = c.finger.tension_step_n / PRIMITIVE_S
            change = np.clip(c.pdip_gain_n_per_s * (self._goal(PDIP_NODE) - self._encoders[1]),
                             -rate, rate) * dt_s
            limit = min(self._geometry.tension_max_n, pdip.peak_ma * c.newton_per_ma)
            tension = float(np.clip(physics.tension_n + change, 0.0, limit))
        else:
            tension = 0.0
        trace = physics.ramp(target, tension, 3 * n)
        mems = self.simulation.sensor.window(trace)
        self._encoders = self.simulation.true_encoders()
        return mems

    def next_datagram(self) -> bytes:
        """One tick as an (unfaulted) datagram."""
        mems = self.tick()
        counts, overflow = mv_to_counts(mems)
        stamp_us = round(self.samples_sent * 1e6 / SAMPLE_RATE_HZ)
        data = encode_datagram(self.sequence, stamp_us, counts, overflow=overflow,
                               chids=self.config.chids)
        self.sequence = (self.sequence + 1) % 2**32
        self.samples_sent += mems.shape[1]
        return data

    # ---- the controller protocol -----------------------------------------------------------
    def handle_line(self, line: bytes) -> bytes | None:
        """The reply (with CR LF) to one command line (without its CR), or None."""
        with self._lock:
            return self._handle(line)

    def _handle(self, line: bytes) -> bytes | None:
        self.commands_seen += 1
        faults = self.config.faults
        forced = None
        for kind in faults.scheduled_at(self.commands_seen):
            if kind in DATAGRAM_FAULTS:
                self._datagram_faults.force(kind)  # counted when the datagram is sent
            elif kind == "sensor_stop":
                self.injected.add(kind)
                self.sensor_stopped = True
            else:
                forced = kind
        if faults.lose_port is not None and self.commands_seen >= faults.lose_port:
            self.injected.add("lose_port")
            self.lose_port()
            return None
        match = _LINE.match(line.replace(b" ", b"").upper())
        if match is None:
            return UNKNOWN
        node_text, name_b, value_b = match.groups()
        name = name_b.decode("ascii")
        nodes = [int(node_text)] if node_text else list(self.motors)
        if any(node not in self.motors for node in nodes):
            return None  # no such node on the bus: nobody answers
        draw = float(self.rng.random())
        if forced == "timeout" or (forced is None and draw < faults.timeout):
            self.injected.add("timeout")
            return None
        if forced == "garbage" or (forced is None and draw < faults.timeout + faults.garbage):
            self.injected.add("garbage")
            return bytes(self.rng.integers(128, 256, size=6, dtype=np.uint8)) + b"\r\n"
        if forced == "overtemp" or (
                forced is None and draw < faults.timeout + faults.garbage + faults.overtemp):
            self.injected.add("overtemp")
            self.overtemperature = True
        if self.overtemperature and name not in ("DI", "TEM", "OST", "POS", "GRC", "ANSW"):
            for motor in self.motors.values():
                motor.enabled = False
            return OVERTEMPERATURE
        if name not in _NEEDS_VALUE | _NO_VALUE:
            return UNKNOWN
        if (name in _NEEDS_VALUE) != (value_b is not None):
            return INVALID
        value = int(value_b) if value_b is not None else 0
        if name == "ANSW":
            if value not in (0, 1, CONFIRM_ALL):
                return INVALID
            self.answer_mode = value
        elif ((name in ("LCC", "LPC", "V") and not 0 <= value <= 100000)
              or (name == "LA" and not -(2**31) <= value < 2**31)):
            return INVALID
        elif name == "M" and not all(self.motors[node].enabled for node in nodes):
            return NOT_AVAILABLE
        replies = [self._apply(node, name, value) for node in nodes]
        if name in _QUERIES:
            return f"{replies[0]}\r\n".encode("ascii")
        return OK if self.answer_mode == CONFIRM_ALL else None

    def _apply(self, node: int, name: str, value: int) -> int:
        motor = self.motors[node]
        if name == "EN":
            motor.enabled = True
        elif name == "DI":
            motor.enabled = False
        elif name == "LCC":
            motor.continuous_ma = value
        elif name == "LPC":
            motor.peak_ma = value
        elif name == "V":
            motor.rpm = value
        elif name == "LA":
            motor.pending_goal = value
        elif name == "M":
            motor.goal_counts = motor.pending_goal
            if node == MCP_NODE:
                self.simulation.anti_windup()
        elif name == "POS":
            return self.counts(node)
        elif name == "GRC":
            if node == PDIP_NODE:
                return round(self.simulation.physics.tension_n / self.config.newton_per_ma)
            return 0
        elif name == "TEM":
            return 85 if self.overtemperature else 38
        elif name == "OST":
            return int(motor.enabled) | (int(self.overtemperature) << 1)
        return 0

    def enabled(self, node: int) -> bool:
        return self.motors[node].enabled

    def lose_port(self) -> None:
        """Close the serial link (the client then sees a lost port)."""
        if not self.port_lost:
            self.port_lost = True
            for fd in (self._master, self._slave):
                with contextlib.suppress(OSError):
                    os.close(fd)

    # ---- serving ---------------------------------------------------------------------------
    def start(self) -> FingerEmulator:
        """Serve both protocols in a background thread."""
        self._thread = threading.Thread(target=self._serve_guarded, name="finger-emulator",
                                        daemon=True)
        self._thread.start()
        return self

    def _serve_guarded(self) -> None:
        try:
            self.serve()
        except BaseException as error:  # the thread reports instead of dying silently
            self.error = error
            LOG.exception("emulator stopped on an error")

    def serve(self, duration_s: float | None = None) -> None:
        """Serve until :meth:`stop` (or for ``duration_s`` of wall time)."""
        c = self.config
        tick_wall_s = c.scans_per_datagram / SAMPLE_RATE_HZ / c.speed
        started = time.monotonic()
        next_tick = started
        pending = b""
        while not self._stop.is_set():
            now = time.monotonic()
            if duration_s is not None and now - started >= duration_s:
                break
            pending = self._serve_serial(pending, max(next_tick - now, 0.0))
            now = time.monotonic()
            if now >= next_tick:  # the serial side is served between ticks even when behind
                with self._lock:
                    datagram = self.next_datagram()
                if not self.sensor_stopped:
                    for data in self._datagram_faults.apply(datagram):
                        self._udp.send_to(data, c.udp_target)
                next_tick += tick_wall_s
                if next_tick < now - 1.0:  # fell far behind: do not burst to catch up
                    next_tick = now + tick_wall_s

    def _serve_serial(self, pending: bytes, wait_s: float) -> bytes:
        """Answer the complete command lines that arrive within ``wait_s``."""
        if self.port_lost:
            time.sleep(min(wait_s, 0.05))
            return b""
        try:
            ready, _, _ = select.select([self._master], [], [], wait_s)
            if not ready:
                return pending
            pending += os.read(self._master, 4096)
        except OSError:
            return b""  # the port was closed by a fault injection
        while b"\r" in pending:
            line, pending = pending.split(b"\r", 1)
            reply = self.handle_line(line)
            if reply is not None and not self.port_lost:
                with contextlib.suppress(OSError):
                    os.write(self._master, reply)
        return pending

    def drain(self) -> None:
        """End the stream: stop the serving thread, send a held-back datagram and one last
        clean datagram (so a fault on the last one is detectable by its successor)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._udp_open and not self.sensor_stopped:
            with self._lock:
                final = self.next_datagram()
            for data in [*self._datagram_faults.flush(), final]:
                self._udp.send_to(data, self.config.udp_target)

    def stop(self) -> None:
        """Stop serving (see :meth:`drain`), release the pty, the socket and the symlink."""
        self.drain()
        self.lose_port()
        self._udp_open = False
        self._udp.close()
        if self.serial_link is not None and os.path.islink(self.serial_link):
            os.unlink(self.serial_link)

    def __enter__(self) -> FingerEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
