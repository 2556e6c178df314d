"""Byte transports for the finger hardware: a serial port and a UDP socket
(docs/design.md#hardware).

The lowest of the three layers (STYLE habit 7): a transport moves bytes and reports a lost
link as :class:`PortLostError`; it knows nothing about commands or datagram fields. The codecs
(:mod:`tactile_rl.envs.hardware.motion`, :mod:`tactile_rl.envs.hardware.mems_udp`) sit on top of it.

Examples:
    >>> port = SerialTransport("loop://", timeout_s=0.01)
    >>> port.write(b"POS\\r\\n")
    >>> port.read_line()
    b'POS\\r\\n'
"""

from __future__ import annotations

import contextlib
import socket
import termios

import serial

from tactile_rl.envs.hardware.link import DEFAULT_BAUDRATE, DEFAULT_UDP_HOST, DEFAULT_UDP_PORT

MAX_DATAGRAM_BYTES = 65535


class TransportError(RuntimeError):
    """A transport failed."""


class PortLostError(TransportError):
    """The serial port or socket went away (unplugged adapter, emulator stopped)."""


class SerialTransport:
    """A serial port opened with :func:`serial.serial_for_url` (a device, a pty, ``loop://``).

    Args:
        url: a device path (``/dev/ttyUSB0``, a pty slave) or a pyserial URL (``loop://``).
        baudrate: line speed; 8 data bits, no parity, 1 stop bit.
        timeout_s: how long :meth:`read_line` waits for a complete line.
    """

    def __init__(self, url: str, *, baudrate: int = DEFAULT_BAUDRATE,
                 timeout_s: float = 0.2) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        self.url = url
        try:
            self._port = serial.serial_for_url(url, baudrate=baudrate, bytesize=serial.EIGHTBITS,
                                               parity=serial.PARITY_NONE,
                                               stopbits=serial.STOPBITS_ONE, timeout=timeout_s)
        except (serial.SerialException, OSError, termios.error) as error:
            raise PortLostError(f"cannot open serial port {url!r}: {error}") from error

    @property
    def timeout_s(self) -> float:
        return float(self._port.timeout)

    @timeout_s.setter
    def timeout_s(self, value: float) -> None:
        self._port.timeout = value

    @property
    def is_open(self) -> bool:
        return bool(self._port.is_open)

    def write(self, data: bytes) -> None:
        """Send ``data`` completely; :class:`PortLostError` when the port is gone."""
        try:
            self._port.write(data)
            self._port.flush()
        except (serial.SerialException, OSError, ValueError, termios.error) as error:
            raise PortLostError(f"serial port {self.url!r} lost while writing: {error}") from error

    def read_line(self, terminator: bytes = b"\r\n") -> bytes:
        """Bytes up to and including ``terminator``, or what arrived before the timeout
        (empty or without the terminator: the caller decides it is a timeout)."""
        try:
            return bytes(self._port.read_until(expected=terminator))
        except (serial.SerialException, OSError, ValueError, TypeError, termios.error) as error:
            raise PortLostError(f"serial port {self.url!r} lost while reading: {error}") from error

    def discard_input(self) -> None:
        """Drop bytes already received (a late reply must not answer the next command)."""
        try:
            self._port.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError, termios.error) as error:
            raise PortLostError(f"serial port {self.url!r} lost: {error}") from error

    def close(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError, termios.error):
            self._port.close()


class UdpTransport:
    """A UDP socket bound to ``host:port`` (port 0: the system picks a free one).

    Args:
        host: bind address; the default is loopback.
        port: bind port.
        receive_buffer_bytes: socket receive buffer asked from the OS (datagrams arriving while
            the env is busy wait there).
    """

    def __init__(self, host: str = DEFAULT_UDP_HOST, port: int = DEFAULT_UDP_PORT, *,
                 receive_buffer_bytes: int = 1 << 21) -> None:
        if not 0 <= port <= 65535:
            raise ValueError(f"UDP port must be in [0, 65535], got {port}")
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer_bytes)
            self._socket.bind((host, port))
        except OSError as error:
            self._socket.close()
            raise TransportError(f"cannot bind UDP {host}:{port}: {error}") from error

    @property
    def address(self) -> tuple[str, int]:
        """The bound ``(host, port)``."""
        host, port = self._socket.getsockname()[:2]
        return str(host), int(port)

    def receive(self, timeout_s: float) -> bytes | None:
        """One datagram, or None when none arrives within ``timeout_s`` (0: do not wait)."""
        self._socket.settimeout(max(timeout_s, 0.0))
        try:
            data, _ = self._socket.recvfrom(MAX_DATAGRAM_BYTES)
        except (TimeoutError, BlockingIOError):
            return None
        except OSError as error:
            raise PortLostError(f"UDP socket {self.address} failed: {error}") from error
        return data

    def send_to(self, data: bytes, address: tuple[str, int]) -> None:
        """Send one datagram to ``address``."""
        try:
            self._socket.sendto(data, address)
        except OSError as error:
            raise PortLostError(f"cannot send UDP to {address}: {error}") from error

    def close(self) -> None:
        self._socket.close()
