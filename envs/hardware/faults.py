"""Fault injection for the emulator (DESIGN 2.9): rates, a spec string, the datagram injector.

A spec is ``name=value`` pairs joined by commas, e.g. ``drop=0.05,garbage=0.01,lose_port=200``:

- per datagram (rates in [0, 1]): ``drop``, ``duplicate``, ``reorder``, ``corrupt``,
  ``truncate`` (at most one fault per datagram, drawn in that order);
- per serial reply (rates in [0, 1]): ``timeout`` (no reply), ``garbage`` (a line that is not
  the protocol's), ``overtemp`` (``Overtemperature``, and the motors are disabled);
- ``lose_port=N`` (integer >= 1): the pseudo-terminal is closed after the N-th command.

``corrupt`` changes a structural field (a channel's CHID, or the magic): the datagram format
has no checksum, so a flipped bit inside a sample value would be undetectable by design.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from envs.hardware.mems_udp import HEADER_BYTES

DATAGRAM_FAULTS = ("drop", "duplicate", "reorder", "corrupt", "truncate")
SERIAL_FAULTS = ("timeout", "garbage", "overtemp")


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
    """Chance a command gets ``Overtemperature`` (the motors then stay disabled)."""
    lose_port: int | None = None
    """Close the serial link after this many commands (None: never)."""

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

    @classmethod
    def parse(cls, spec: str) -> FaultSpec:
        """A :class:`FaultSpec` from ``name=value,...`` (the empty string: no faults).

        Examples:
            >>> FaultSpec.parse("drop=0.1,lose_port=5").lose_port
            5
        """
        known = {f.name for f in fields(cls)}
        values: dict[str, float | int] = {}
        for item in filter(None, (part.strip() for part in spec.split(","))):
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
        return cls(**values)  # type: ignore[arg-type]


@dataclass
class InjectedFaults:
    """How many faults of each kind were injected (the tests compare with what was seen)."""

    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys((*DATAGRAM_FAULTS, *SERIAL_FAULTS, "lose_port"),
                                              0))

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
