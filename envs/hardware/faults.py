"""Fault injection for the emulator (docs/design.md#emulator): rates, a spec string, the datagram
injector.

A spec is ``name=value`` pairs joined by commas, e.g. ``drop=0.05,garbage=0.01,lose_port=200``:

- per datagram (rates in [0, 1]): ``drop``, ``duplicate``, ``reorder``, ``corrupt``,
  ``truncate`` (at most one fault per datagram, drawn in that order);
- per serial reply (rates in [0, 1]): ``timeout`` (no reply), ``garbage`` (a line that is not
  the protocol's), ``overtemp`` (``Overtemperature - drive disabled``, and the motors are
  disabled);
- ``lose_port=N`` (integer >= 1): the pseudo-terminal is closed after the N-th command;
- scheduled, ``kind@N`` (N >= 1, any number of them): one fault at the N-th serial command
  the emulator receives, retries included. ``timeout``, ``garbage`` and ``overtemp`` answer
  that command so; ``drop``, ``duplicate``, ``reorder``, ``corrupt`` and ``truncate`` hit the
  next datagram sent after it; ``sensor_stop`` ends the MEMS stream there (an unplugged
  sensor). A run's command count is fixed (14 to open a session, 10 per reset or primitive),
  so a test can place a fault in a chosen episode: ``timeout@300,timeout@301,timeout@302`` is
  one command that times out three times in a row.

``corrupt`` changes a structural field (a channel's CHID, or the magic): the datagram format
has no checksum, so a flipped bit inside a sample value would be undetectable by design.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from tactile_rl.envs.hardware.mems_udp import HEADER_BYTES

DATAGRAM_FAULTS = ("drop", "duplicate", "reorder", "corrupt", "truncate")
SERIAL_FAULTS = ("timeout", "garbage", "overtemp")
SCHEDULED_FAULTS = (*DATAGRAM_FAULTS, *SERIAL_FAULTS, "sensor_stop")
"""The kinds a ``kind@N`` item can schedule."""


@dataclass(frozen=True)
class FaultSpec:
    """Rates of the faults the emulator injects (all off by default)."""

    drop: float = 0.0
    """Chance a datagram is not sent."""
    duplicate: float = 0.0
    """Chance a datagram is sent twice."""
    reorder: float = 0.0
    """Chance a datagram is held back and sent after the next one."""
    corrupt: float = 0.0
    """Chance a datagram's CHID or magic is damaged."""
    truncate: float = 0.0
    """Chance a datagram is cut short."""
    timeout: float = 0.0
    """Chance a command gets no reply."""
    garbage: float = 0.0
    """Chance a command gets a garbage line."""
    overtemp: float = 0.0
    """Chance a command gets ``Overtemperature - drive disabled`` (the motors then stay
    disabled)."""
    lose_port: int | None = None
    """Close the serial link after this many commands (None: never)."""
    scheduled: tuple[tuple[str, int], ...] = ()
    """``(kind, N)``: one fault of ``kind`` (``SCHEDULED_FAULTS``) at the N-th command."""

    def __post_init__(self) -> None:
        for name in (*DATAGRAM_FAULTS, *SERIAL_FAULTS):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"fault rate {name} must be in [0, 1], got {value}")
        if sum(getattr(self, n) for n in DATAGRAM_FAULTS) > 1.0:
            raise ValueError("the datagram fault rates must sum to at most 1")
        if sum(getattr(self, n) for n in SERIAL_FAULTS) > 1.0:
            raise ValueError("the serial fault rates must sum to at most 1")
        if self.lose_port is not None and self.lose_port < 1:
            raise ValueError(f"lose_port must be >= 1 command, got {self.lose_port}")
        for kind, command in self.scheduled:
            if kind not in SCHEDULED_FAULTS:
                raise ValueError(f"unknown scheduled fault {kind!r}; known: "
                                 f"{', '.join(SCHEDULED_FAULTS)}")
            if command < 1:
                raise ValueError(f"a scheduled fault needs a command number >= 1, got "
                                 f"{kind}@{command}")
        if len(set(self.scheduled)) != len(self.scheduled):
            raise ValueError("a scheduled fault (kind@N) is given twice")

    def scheduled_at(self, command: int) -> list[str]:
        """The scheduled fault kinds of the ``command``-th command (1-based)."""
        return [kind for kind, n in self.scheduled if n == command]

    @classmethod
    def parse(cls, spec: str) -> FaultSpec:
        """A :class:`FaultSpec` from ``name=value,...`` (the empty string: no faults).

        Examples:
            >>> FaultSpec.parse("drop=0.1,lose_port=5").lose_port
            5
            >>> FaultSpec.parse("overtemp@300").scheduled
            (('overtemp', 300),)
        """
        known = {f.name for f in fields(cls)} - {"scheduled"}
        values: dict[str, float | int] = {}
        scheduled: list[tuple[str, int]] = []
        for item in filter(None, (part.strip() for part in spec.split(","))):
            if "@" in item:
                kind, _, number = (part.strip() for part in item.partition("@"))
                try:
                    scheduled.append((kind, int(number)))
                except ValueError:
                    raise ValueError(f"scheduled fault {item!r} needs a command number: "
                                     f"kind@N") from None
                continue
            name, sep, text = item.partition("=")
            name = name.strip()
            if not sep:
                raise ValueError(f"fault {item!r} needs a value: name=value")
            if name not in known:
                raise ValueError(f"unknown fault {name!r}; known: {', '.join(sorted(known))}")
            if name in values:
                raise ValueError(f"fault {name!r} given twice")
            try:
                values[name] = int(text) if name == "lose_port" else float(text)
            except ValueError:
                kind = "an integer" if name == "lose_port" else "a number"
                raise ValueError(f"fault {name!r} needs {kind}, got {text!r}") from None
        return cls(**values, scheduled=tuple(scheduled))  # type: ignore[arg-type]


@dataclass
class InjectedFaults:
    """How many faults of each kind were injected (the tests compare with what was seen)."""

    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys((*SCHEDULED_FAULTS, "lose_port"), 0))

    def add(self, name: str) -> None:
        self.counts[name] += 1


class DatagramFaultInjector:
    """Applies the datagram faults of a spec to a stream of datagrams.

    Args:
        spec: the rates.
        rng: the generator of the draws.
        injected: where injections are counted.
    """

    def __init__(self, spec: FaultSpec, rng: np.random.Generator,
                 injected: InjectedFaults) -> None:
        self.spec, self.rng, self.injected = spec, rng, injected
        self._held: bytes | None = None
        self._forced: list[str] = []

    def force(self, kind: str) -> None:
        """Apply ``kind`` (one of ``DATAGRAM_FAULTS``) to the next datagram (a scheduled
        fault); the rate draw is still made, so the draws of later datagrams do not shift."""
        if kind not in DATAGRAM_FAULTS:
            raise ValueError(f"{kind!r} is not a datagram fault ({', '.join(DATAGRAM_FAULTS)})")
        self._forced.append(kind)

    def apply(self, datagram: bytes) -> list[bytes]:
        """The datagrams to send, in order, for one produced ``datagram``."""
        out: list[bytes] = []
        draw = float(self.rng.random())
        edge = 0.0
        kind = "none"
        for name in DATAGRAM_FAULTS:
            edge += getattr(self.spec, name)
            if draw < edge:
                kind = name
                break
        if self._forced:
            kind = self._forced.pop(0)
        if kind == "drop":
            out = []
        elif kind == "duplicate":
            out = [datagram, datagram]
        elif kind == "reorder" and self._held is None:
            self._held = datagram
            self.injected.add("reorder")
            return []
        elif kind == "corrupt":
            out = [self._corrupt(datagram)]
        elif kind == "truncate":
            out = [datagram[: int(self.rng.integers(0, len(datagram) - 1))]]
        else:
            out = [datagram]
            kind = "none"
        if kind != "none":
            self.injected.add(kind)
        if self._held is not None and kind == "none":
            # Released only after a datagram the receiver will accept, so it arrives late.
            out.append(self._held)
            self._held = None
        return out

    def flush(self) -> list[bytes]:
        """A held-back datagram, at the end of a stream."""
        held, self._held = self._held, None
        return [] if held is None else [held]

    def _corrupt(self, datagram: bytes) -> bytes:
        data = bytearray(datagram)
        if self.rng.random() < 0.5:
            data[0] ^= 0x20  # the magic
        else:
            n_status = (len(data) - HEADER_BYTES) // 4
            pos = HEADER_BYTES + 4 * int(self.rng.integers(n_status))
            data[pos] = (data[pos] & 0xE0) | (((data[pos] & 0x1F) + 1) % 32)  # a wrong CHID
        return bytes(data)
