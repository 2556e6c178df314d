"""The link to the real finger, in a module of the standard library alone: where the finger is
(the serial port, the MEMS stream's address), how patient to be with it (reply timeouts,
retries, the window timeout) and how the ADC's channels are numbered (the CHID map), with
their defaults and parsers. The command line builds ``explore --env finger-hw``'s, ``emulate``'s
and ``calibrate``'s options from them without importing the drivers (pyserial, NumPy, torch).
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_BAUDRATE = 9600
"""The controllers' default line speed (8N1)."""
DEFAULT_UDP_HOST = "127.0.0.1"
"""The MEMS stream's default bind address: loopback, so nothing listens on a network."""
DEFAULT_UDP_PORT = 5005
"""The MEMS stream's default UDP port."""
WINDOW_TIMEOUT_S = 2.0
"""Wall time allowed beyond a MEMS window's nominal span before it is assembled as is."""
N_CHANNELS = 16
"""The finger's MEMS channels (the ADS1258's 16 inputs)."""
CHID_MAX = 0x1D
"""The largest channel ID the ADS1258 reports (0x18..0x1D are its internal monitors)."""
SINGLE_ENDED_CHIDS = tuple(range(0x08, 0x18))
"""AIN0..AIN15 as the ADS1258 numbers them: the finger's 16 channels, the default map."""
DIFFERENTIAL_CHIDS = tuple(range(0x00, 0x08))
"""DIFF0..DIFF7 (a board wired differentially has 8 channels)."""


def parse_host_port(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> ``(host, port)`` with a clear error.

    Examples:
        >>> parse_host_port("127.0.0.1:5005")
        ('127.0.0.1', 5005)
    """
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"--udp must be HOST:PORT, got {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"--udp port must be an integer, got {port_text!r}") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"--udp port must be in [1, 65535], got {port}")
    return host, port


def describe_chids(chids: tuple[int, ...]) -> str:
    """``0x08..0x17`` for a run of consecutive IDs, else the IDs joined by commas.

    Examples:
        >>> describe_chids(SINGLE_ENDED_CHIDS)
        '0x08..0x17'
        >>> describe_chids((8, 3))
        '0x08,0x03'
    """
    if len(chids) > 1 and list(chids) == list(range(chids[0], chids[0] + len(chids))):
        return f"0x{chids[0]:02X}..0x{chids[-1]:02X}"
    return ",".join(f"0x{c:02X}" for c in chids)


def parse_chid_map(text: str, channels: int = N_CHANNELS) -> tuple[int, ...]:
    """The CHID of each channel from ``--chid-map``: ``single-ended`` (AIN0..AIN15 =
    0x08..0x17), ``differential`` (DIFF0..DIFF7 = 0x00..0x07), a range ``FIRST..LAST`` or a
    comma list (decimal or 0x hex), one distinct CHID (0..0x1D) per channel in order.

    Examples:
        >>> parse_chid_map("single-ended") == SINGLE_ENDED_CHIDS
        True
        >>> parse_chid_map("0..3", channels=4)
        (0, 1, 2, 3)
    """
    name = text.strip().lower()
    if name in ("single-ended", "single_ended"):
        chids = SINGLE_ENDED_CHIDS
    elif name == "differential":
        chids = DIFFERENTIAL_CHIDS
    else:
        try:
            if ".." in name:
                first, _, last = name.partition("..")
                chids = tuple(range(int(first, 0), int(last, 0) + 1))
            else:
                chids = tuple(int(part, 0) for part in name.split(","))
        except ValueError:
            raise ValueError(f"--chid-map must be single-ended, differential, FIRST..LAST or a "
                             f"comma list of CHIDs, got {text!r}") from None
    if len(chids) != channels:
        raise ValueError(f"--chid-map {text!r} gives {len(chids)} channels; the stream has "
                         f"{channels}")
    if any(not 0 <= c <= CHID_MAX for c in chids) or len(set(chids)) != len(chids):
        raise ValueError(f"--chid-map {text!r}: CHIDs must be distinct and in "
                         f"0x00..0x{CHID_MAX:02X}")
    return chids


@dataclass(frozen=True)
class RetryPolicy:
    """How long to wait for a reply and how often to send a command."""

    timeout_s: float = 0.2
    """Time allowed for one complete reply line."""
    max_attempts: int = 3
    """Sends of one command before giving up (1: no retry)."""

    def __post_init__(self) -> None:
        if self.timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s}")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {self.max_attempts}")


@dataclass(frozen=True)
class HardwareLink:
    """Where the finger is and how patient to be with it (``--env finger-hw``).

    None of it is part of what the learner is: a resumed run may use another port.
    """

    serial: str = ""
    """The controllers' serial port: a device (/dev/ttyUSB0), a pty (the emulator's
    --serial-link) or a pyserial URL."""
    udp: str = f"{DEFAULT_UDP_HOST}:{DEFAULT_UDP_PORT}"
    """HOST:PORT the MEMS datagrams arrive at (the env binds it)."""
    calibration: str = ""
    """Path of the encoder calibration file from `tactile-rl calibrate`; empty: the run
    folder's calibration.json, measured at the start of the run if it is not there."""
    baudrate: int = DEFAULT_BAUDRATE
    """Serial line speed (8N1)."""
    reply_timeout_s: float = RetryPolicy.timeout_s
    """Time allowed for one controller reply before the command is sent again."""
    max_attempts: int = RetryPolicy.max_attempts
    """Sends of one command before its timeouts (or garbage replies) stop the run."""
    window_timeout_s: float = WINDOW_TIMEOUT_S
    """Wall time allowed beyond a MEMS window's span before it is assembled as is (no datagram
    at all in that time stops the run)."""
    chid_map: str = "single-ended"
    """The ADS1258 channel ID (CHID) of each MEMS channel: single-ended (AIN0..AIN15 =
    0x08..0x17, the finger's wiring), differential (0x00..0x07), FIRST..LAST or a comma
    list."""

    def __post_init__(self) -> None:
        parse_host_port(self.udp)
        parse_chid_map(self.chid_map)
        RetryPolicy(self.reply_timeout_s, self.max_attempts)  # validates both
        if not self.window_timeout_s > 0:
            raise ValueError(f"window_timeout_s must be > 0, got {self.window_timeout_s}")
