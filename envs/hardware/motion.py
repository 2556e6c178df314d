"""``SerialMotionController``: the Faulhaber MCDC-style ASCII codec
(docs/design.md#motion-protocol).

Wire format: a command is an optional node number, letters, an optional signed integer and
CR (``b"1LA-1200\\r"``); every reply is one line ended by CR LF. Node 1 drives the MCP, node 2
the PDIP tendon; no node prefix addresses every node on the bus.

Confirmation, as the controllers' manual states it: a query (``POS``, ``GRC``, ``TEM``,
``OST``) always answers an integer line; a setting command (``EN``, ``DI``, ``LCC``, ``LA``,
``M``, ...) answers ``OK`` only after ``ANSW2`` ("all commands with confirmation"), and nothing
at all after ``ANSW0``/``ANSW1`` when it succeeds. :meth:`SerialMotionController.open_session`
therefore sends ``ANSW2`` to every node (accepting ``OK`` or silence to that command itself,
since the manual does not say which mode's rule applies to it) and then a ``POS`` query, which
proves the node is there. A failed command answers one of the manual's error lines
(:data:`ERROR_REPLIES`), matched by its leading words (firmware versions differ in the suffix
and the dash: ``Overtemperature - drive disabled``) and raised as a named exception.

Retry rule (:class:`RetryPolicy`): a command whose reply does not arrive within
``timeout_s`` or is garbage (not ASCII, not the expected form) is sent again after the input
is flushed, up to ``max_attempts`` sends in all; then :class:`MotionTimeoutError` or
:class:`GarbageReplyError` is raised. Every command used is idempotent (set a value, start the
move to the same target), so a repeat is safe. Error replies are never retried: the device
said what is wrong. A lost port (:class:`~tactile_rl.envs.hardware.transport.PortLostError`) is
never
retried.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

from tactile_rl.envs.hardware.link import RetryPolicy
from tactile_rl.envs.hardware.transport import PortLostError, SerialTransport

LOG = logging.getLogger(__name__)
MCP_NODE = 1
PDIP_NODE = 2
QUERIES = ("POS", "GRC", "TEM", "OST")
"""Commands whose reply is an integer."""
COMMANDS = ("EN", "DI", "ANSW", "LCC", "LPC", "LA", "M", "V", *QUERIES)
"""Every command this codec sends."""
_INTEGER = re.compile(rb"^[+-]?\d{1,11}$")
_NAME = re.compile(r"^[A-Z]+$")


class MotionError(RuntimeError):
    """A motion controller failed; the message names the node and command."""


class ControllerReplyError(MotionError):
    """The controller answered a command with an error line."""


class UnknownCommandError(ControllerReplyError):
    """Reply ``Unknown command``: the controller does not know the command."""


class InvalidParameterError(ControllerReplyError):
    """Reply ``Invalid parameter``: the value is out of the controller's range."""


class CommandNotAvailableError(ControllerReplyError):
    """Reply ``Command not available``: the command exists but not in this mode or firmware."""


class OvertemperatureError(ControllerReplyError):
    """Reply ``Overtemperature - drive disabled``: the motor is too hot and was disabled; it
    must cool before running again."""


class MotionTimeoutError(MotionError):
    """No complete reply within the timeout, ``max_attempts`` times in a row."""


class GarbageReplyError(MotionError):
    """Replies that are not valid protocol lines, ``max_attempts`` times in a row."""


ERROR_REPLIES: dict[bytes, type[ControllerReplyError]] = {
    b"Unknown command": UnknownCommandError,
    b"Invalid parameter": InvalidParameterError,
    b"Command not available": CommandNotAvailableError,
    b"Overtemperature": OvertemperatureError,
}
"""The leading words of the manual's error lines and the exception each raises (a reply that
starts with them, in any case, is that error: ``Overtemperature - drive disabled`` included)."""
CONFIRM_ALL = 2
"""``ANSW2``: every command is confirmed (a setting command by ``OK``)."""


def error_reply(body: bytes) -> bytes | None:
    """The :data:`ERROR_REPLIES` key a reply line starts with, or None.

    Examples:
        >>> error_reply(b"Overtemperature - drive disabled")
        b'Overtemperature'
        >>> error_reply(b"OK") is None
        True
    """
    lowered = body.strip().lower()
    for words in ERROR_REPLIES:
        if lowered.startswith(words.lower()):
            return words
    return None


@dataclass
class MotionCounters:
    """What went wrong on the serial link so far (the run's metrics carry them)."""

    commands: int = 0
    timeouts: int = 0
    garbage: int = 0
    retries: int = 0
    error_replies: dict[str, int] = field(default_factory=dict)
    port_lost: int = 0

    def as_dict(self) -> dict[str, int]:
        flat = {k: v for k, v in asdict(self).items() if k != "error_replies"}
        for text, count in self.error_replies.items():
            flat[error_counter_name(text)] = count
        return flat

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Every key :meth:`as_dict` can have (an error reply's only once it was seen)."""
        errors = (error_counter_name(line.decode("ascii")) for line in ERROR_REPLIES)
        return (*cls().as_dict(), *errors)


def error_counter_name(text: str) -> str:
    """The counter of an error reply: ``Invalid parameter`` -> ``error_invalid_parameter``."""
    return "error_" + text.lower().replace(" ", "_")


def encode_command(node: int | None, name: str, value: int | None = None) -> bytes:
    """The bytes of one command: ``[node]NAME[value]\\r``.

    Examples:
        >>> encode_command(1, "LA", -1200)
        b'1LA-1200\\r'
        >>> encode_command(None, "DI")
        b'DI\\r'
    """
    if not _NAME.match(name):
        raise ValueError(f"a command name is upper-case letters, got {name!r}")
    if node is not None and not 0 <= node <= 127:
        raise ValueError(f"node must be in [0, 127], got {node}")
    prefix = "" if node is None else str(int(node))
    suffix = "" if value is None else str(int(value))
    return f"{prefix}{name}{suffix}\r".encode("ascii")


class SerialMotionController:
    """The MCP and PDIP controllers on one bus (or one port per node).

    Args:
        transports: one transport for the bus, or ``{node: transport}`` for a port per motor.
        retry: the timeout and retry rule.
        nodes: the nodes that exist (every one is disabled by :meth:`disable_all`).
    """

    def __init__(self, transports: SerialTransport | dict[int, SerialTransport], *,
                 retry: RetryPolicy | None = None,
                 nodes: Sequence[int] = (MCP_NODE, PDIP_NODE)) -> None:
        self.retry = retry if retry is not None else RetryPolicy()
        self.nodes = tuple(nodes)
        if isinstance(transports, dict):
            missing = [n for n in self.nodes if n not in transports]
            if missing:
                raise ValueError(f"no transport for node(s) {missing}")
            self._ports = dict(transports)
        else:
            self._ports = {n: transports for n in self.nodes}
        for port in self._ports.values():
            port.timeout_s = self.retry.timeout_s
        self.counters = MotionCounters()
        self.confirmed: set[int] = set()
        """The nodes :meth:`open_session` put in ``ANSW2`` mode (and that answered POS)."""

    def _port(self, node: int | None) -> SerialTransport:
        return self._ports[self.nodes[0] if node is None else node]

    # ---- one command -----------------------------------------------------------------------
    def command(self, node: int | None, name: str, value: int | None = None, *,
                silence_ok: bool = False) -> bytes:
        """Send a command and return its reply line without CR LF (retry rule: module doc).

        Args:
            silence_ok: no reply within the timeout is a success (returns ``b""``, no retry):
                for ``ANSW`` itself, whose own confirmation the manual leaves open.

        Raises:
            ControllerReplyError: a named subclass for each error line.
            MotionTimeoutError, GarbageReplyError: after ``max_attempts`` sends.
            PortLostError: the port went away.
        """
        wire = encode_command(node, name, value)
        port = self._port(node)
        self.counters.commands += 1
        what = f"{wire.decode('ascii').strip()!r} (node {node if node is not None else 'all'})"
        last = ""
        for attempt in range(self.retry.max_attempts):
            if attempt:
                self.counters.retries += 1
            try:
                port.discard_input()
                port.write(wire)
                line = port.read_line()
            except PortLostError:
                self.counters.port_lost += 1
                raise
            if not line and silence_ok:
                return b""
            if not line.endswith(b"\r\n"):
                self.counters.timeouts += 1
                last = "timeout"
                LOG.warning("no reply to %s within %.3f s (attempt %d/%d, got %r)", what,
                            self.retry.timeout_s, attempt + 1, self.retry.max_attempts, line)
                continue
            body = line[:-2]
            words = error_reply(body)
            if words is not None:
                key, text = words.decode("ascii"), body.decode("ascii", errors="replace")
                self.counters.error_replies[key] = self.counters.error_replies.get(key, 0) + 1
                LOG.error("controller answered %s with %r", what, text)
                raise ERROR_REPLIES[words](f"controller answered {what} with {text!r}")
            if self._well_formed(name, body):
                return body
            self.counters.garbage += 1
            last = "garbage"
            LOG.warning("garbage reply %r to %s (attempt %d/%d)", body, what, attempt + 1,
                        self.retry.max_attempts)
        if last == "timeout":
            hint = ("a setting command answers OK only after ANSW2: was the controller "
                    "power-cycled? Otherwise check the cable, power and baud rate"
                    if name not in (*QUERIES, "ANSW") and node in self.confirmed
                    else "check the cable, power and baud rate")
            raise MotionTimeoutError(f"no reply to {what} within {self.retry.timeout_s} s, "
                                     f"{self.retry.max_attempts} attempts; {hint}")
        raise GarbageReplyError(f"garbage replies to {what}, {self.retry.max_attempts} attempts;"
                                f" check the baud rate (8N1) and that nothing else uses the port")

    @staticmethod
    def _well_formed(name: str, body: bytes) -> bool:
        if name in QUERIES:
            return bool(_INTEGER.match(body))
        return body == b"OK"

    def query(self, node: int, name: str) -> int:
        """An integer query (``POS``, ``GRC``, ``TEM``, ``OST``)."""
        if name not in QUERIES:
            raise ValueError(f"{name!r} is not a query; queries are {', '.join(QUERIES)}")
        return int(self.command(node, name))

    # ---- the command set -------------------------------------------------------------------
    def open_session(self) -> None:
        """``ANSW2`` on every node (from now on every command is confirmed), then ``POS``
        (always answered), so a node that is not there fails here with a timeout."""
        for node in self.nodes:
            self.command(node, "ANSW", CONFIRM_ALL, silence_ok=True)
            self.position(node)
            self.confirmed.add(node)

    def enable(self, node: int) -> None:
        self.command(node, "EN")

    def disable(self, node: int) -> None:
        self.command(node, "DI")

    def disable_all(self) -> list[str]:
        """``DI`` to every node, each tried even if another fails; returns the failures.

        It never raises: it runs on the way out of errors, close and Ctrl-C.
        """
        failures = []
        for node in self.nodes:
            try:
                self.disable(node)
            except (MotionError, PortLostError) as error:
                failures.append(f"node {node}: {error}")
                LOG.error("could not disable node %d: %s", node, error)
        return failures

    def set_current_limits(self, node: int, continuous_ma: int, peak_ma: int) -> None:
        """``LCC`` and ``LPC``: the currents that bound the torque (MCP) or tension (PDIP)."""
        if not 0 <= continuous_ma <= peak_ma:
            raise ValueError(f"current limits need 0 <= continuous <= peak, got "
                             f"{continuous_ma} and {peak_ma} mA")
        self.command(node, "LCC", continuous_ma)
        self.command(node, "LPC", peak_ma)

    def set_velocity(self, node: int, rpm: int) -> None:
        self.command(node, "V", rpm)

    def move_absolute(self, node: int, counts: int) -> None:
        """``LA<counts>`` then ``M``: start a move to an absolute encoder position."""
        self.command(node, "LA", counts)
        self.command(node, "M")

    def position(self, node: int) -> int:
        """``POS``: the encoder (counts)."""
        return self.query(node, "POS")

    def current_ma(self, node: int) -> int:
        """``GRC``: the motor current (mA)."""
        return self.query(node, "GRC")

    def temperature_c(self, node: int) -> int:
        """``TEM``: the housing temperature (deg C)."""
        return self.query(node, "TEM")

    def status(self, node: int) -> int:
        """``OST``: the status bits."""
        return self.query(node, "OST")

    def close(self) -> None:
        for port in set(self._ports.values()):
            port.close()
