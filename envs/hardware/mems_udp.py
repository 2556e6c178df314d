"""``MemsUdpReceiver``: the MEMS datagram codec and the window assembler (DESIGN 2.9).

Datagram layout (big-endian)::

    offset size    field
    0      4       magic b"MEMS"
    4      1       version = 1
    5      1       channels C (16)
    6      2       scans N in this datagram
    8      4       sequence number (u32, +1 per datagram, wraps at 2**32)
    12     8       timestamp of the first scan, microseconds (u64)
    20     N*C*4   scans, channel-major within a scan: an ADS1258 status byte
                   (bit 7 NEW, bit 6 OVF, bit 5 unused here, bits 4..0 CHID) then the
                   sample as 3 bytes of signed 24-bit two's complement

Validation (each failure discards the datagram and is counted and logged): shorter than
its header or than ``20 + N*C*4`` -> *truncated*; wrong magic, version or channel count,
``N == 0``, longer than ``20 + N*C*4``, or a CHID that is not the channel's -> *corrupted*
(channels are never mixed). The format has no checksum, so a flipped bit inside a sample
value cannot be detected; every structural field is checked. A sample whose NEW bit is clear
is stale: it is not used (counted as ``stale_samples``, the sample is missing). OVF samples
are kept (the value is the clipped one) and counted.

Sequence tracking: ``expected = last + 1 (mod 2**32)``. A sequence number ahead of it by
``d < 2**31`` counts ``d - 1`` datagrams as *dropped*; one that later fills such a gap is
*reordered* and is taken back from *dropped*; one already received is *duplicated* (its
samples are not stored again); one behind and never seen is *reordered* (late), unless it is
more than :data:`RESTART_BEHIND` behind: then the sender restarted, and the receiver starts
over (``restarts``; stored samples are cleared, so no window mixes the two streams).

Time alignment: scan ``i`` of a datagram with first-scan timestamp ``t`` (us) occupies sample
slot ``round(t * rate_hz / 1e6) + i``. A step's window is the ``n`` slots that follow the
last slot received before the step's move was commanded (:meth:`MemsUdpReceiver.next_slot`).

Missing-sample rule (:class:`WindowPolicy`): a window whose missing samples are at most
``max_missing_fraction`` of it, with no run longer than ``max_gap_samples`` in any channel,
is repaired per channel by linear interpolation between the nearest received samples (held
flat at the window's edges) and is marked ``repaired`` with the number of samples filled;
any other window raises :class:`MemsWindowError`. Nothing is filled silently.
"""

from __future__ import annotations

import logging
import struct
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from envs.hardware.transport import UdpTransport

LOG = logging.getLogger(__name__)
MAGIC = b"MEMS"
VERSION = 1
HEADER = struct.Struct(">4sBBHIQ")
HEADER_BYTES = HEADER.size  # 20
BYTES_PER_SAMPLE = 4
STATUS_NEW = 0x80
STATUS_OVF = 0x40
CHID_MASK = 0x1F
SAMPLE_MIN = -(2**23)
SAMPLE_MAX = 2**23 - 1
SEQUENCE_MOD = 2**32
RESTART_BEHIND = 4096
"""A sequence number this far behind the last one (and never seen) means the sender
restarted: the receiver starts over (counted as ``restarts``)."""
N_CHANNELS = 16
SAMPLE_RATE_HZ = 380.0
FULL_SCALE_MV = 2500.0
"""The ADC's full scale: code 2**23 - 1 is +FULL_SCALE_MV (the simulated sensor's range)."""


class DatagramError(ValueError):
    """A datagram failed validation; ``kind`` is ``truncated`` or ``corrupted``."""

    kind = "corrupted"


class TruncatedDatagramError(DatagramError):
    kind = "truncated"


class CorruptedDatagramError(DatagramError):
    kind = "corrupted"


class MemsWindowError(RuntimeError):
    """A window has too much missing data to be repaired by the stated rule."""


@dataclass(frozen=True)
class Datagram:
    """One decoded datagram."""

    sequence: int
    timestamp_us: int
    counts: NDArray[np.int32]
    """[C, N] the samples in ADC codes."""
    new: NDArray[np.bool_]
    """[C, N] the NEW bits."""
    overflow: NDArray[np.bool_]
    """[C, N] the OVF bits."""


def mv_to_counts(values_mv: NDArray[np.float64],
                 full_scale_mv: float = FULL_SCALE_MV) -> tuple[NDArray[np.int32],
                                                               NDArray[np.bool_]]:
    """ADC codes of millivolt values and where they overflowed (clipped)."""
    codes = np.round(np.asarray(values_mv) * (2**23) / full_scale_mv)
    overflow = (codes < SAMPLE_MIN) | (codes > SAMPLE_MAX)
    return np.clip(codes, SAMPLE_MIN, SAMPLE_MAX).astype(np.int32), overflow


def counts_to_mv(counts: NDArray[np.integer] | NDArray[np.floating],
                 full_scale_mv: float = FULL_SCALE_MV) -> NDArray[np.float64]:
    return np.asarray(counts, dtype=np.float64) * (full_scale_mv / 2**23)


def encode_datagram(sequence: int, timestamp_us: int, counts: NDArray[np.integer], *,
                    new: NDArray[np.bool_] | None = None,
                    overflow: NDArray[np.bool_] | None = None,
                    chids: tuple[int, ...] | None = None) -> bytes:
    """The bytes of one datagram.

    Args:
        sequence: sequence number, reduced mod 2**32.
        timestamp_us: timestamp of the first scan (us, >= 0).
        counts: [C, N] samples in ADC codes (-2**23 .. 2**23 - 1).
        new: [C, N] NEW bits (default: all set).
        overflow: [C, N] OVF bits (default: none).
        chids: the CHID of each channel (default: its index).
    """
    counts = np.asarray(counts)
    if counts.ndim != 2 or counts.shape[1] == 0:
        raise ValueError(f"counts must be [channels, scans >= 1], got {counts.shape}")
    if counts.min() < SAMPLE_MIN or counts.max() > SAMPLE_MAX:
        raise ValueError("counts must fit signed 24 bits")
    if timestamp_us < 0:
        raise ValueError(f"timestamp_us must be >= 0, got {timestamp_us}")
    c, n = counts.shape
    chid = np.arange(c) if chids is None else np.asarray(chids)
    status = (chid[:, None] & CHID_MASK).astype(np.uint8) * np.ones((1, n), dtype=np.uint8)
    status |= np.where(np.ones_like(counts, dtype=bool) if new is None else new,
                       STATUS_NEW, 0).astype(np.uint8)
    if overflow is not None:
        status |= np.where(overflow, STATUS_OVF, 0).astype(np.uint8)
    raw = counts.astype(np.int64) & 0xFFFFFF
    body = np.empty((n, c, BYTES_PER_SAMPLE), dtype=np.uint8)  # [scan, channel, byte]
    body[:, :, 0] = status.T
    body[:, :, 1] = (raw.T >> 16) & 0xFF
    body[:, :, 2] = (raw.T >> 8) & 0xFF
    body[:, :, 3] = raw.T & 0xFF
    header = HEADER.pack(MAGIC, VERSION, c, n, sequence % SEQUENCE_MOD, timestamp_us)
    return header + body.tobytes()


def decode_datagram(data: bytes, channels: int = N_CHANNELS,
                    chids: tuple[int, ...] | None = None) -> Datagram:
    """Validate and decode one datagram (every field; see the module doc).

    Raises:
        TruncatedDatagramError, CorruptedDatagramError: with what was wrong.
    """
    if len(data) < HEADER_BYTES:
        raise TruncatedDatagramError(f"datagram of {len(data)} bytes is shorter than the "
                                     f"{HEADER_BYTES}-byte header")
    magic, version, c, n, sequence, timestamp_us = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise CorruptedDatagramError(f"bad magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise CorruptedDatagramError(f"unsupported version {version}, expected {VERSION}")
    if c != channels:
        raise CorruptedDatagramError(f"datagram has {c} channels, expected {channels}")
    if n == 0:
        raise CorruptedDatagramError("datagram announces 0 scans")
    expected = HEADER_BYTES + n * c * BYTES_PER_SAMPLE
    if len(data) < expected:
        raise TruncatedDatagramError(f"datagram of {len(data)} bytes, {n} scans x {c} "
                                     f"channels need {expected}")
    if len(data) > expected:
        raise CorruptedDatagramError(f"datagram of {len(data)} bytes, {n} scans x {c} "
                                     f"channels need exactly {expected}")
    body = np.frombuffer(data, dtype=np.uint8, offset=HEADER_BYTES).reshape(n, c, 4)
    status = body[:, :, 0].T  # [C, N]
    want = np.arange(c) if chids is None else np.asarray(chids)
    bad = np.argwhere((status & CHID_MASK) != (want[:, None] & CHID_MASK))
    if len(bad):
        ch, scan = (int(v) for v in bad[0])
        raise CorruptedDatagramError(
            f"CHID mismatch: scan {scan} position {ch} carries CHID {status[ch, scan] & 31}, "
            f"expected {int(want[ch]) & 31} ({len(bad)} mismatches; datagram discarded)")
    raw = ((body[:, :, 1].astype(np.int32) << 16) | (body[:, :, 2].astype(np.int32) << 8)
           | body[:, :, 3].astype(np.int32)).T
    counts = raw - ((raw & 0x800000) << 1)  # 24-bit two's complement
    return Datagram(sequence=int(sequence), timestamp_us=int(timestamp_us),
                    counts=counts.astype(np.int32), new=(status & STATUS_NEW) != 0,
                    overflow=(status & STATUS_OVF) != 0)


@dataclass(frozen=True)
class WindowPolicy:
    """The missing-sample rule of a window (module doc)."""

    max_missing_fraction: float = 0.2
    """Largest share of a channel's samples that may be repaired (0.2 of 125: two lost
    datagrams of 10 scans, or one of 25)."""
    max_gap_samples: int = 25
    """Longest run of missing samples in one channel that may be repaired (25: 66 ms)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.max_missing_fraction < 1.0:
            raise ValueError(f"max_missing_fraction must be in [0, 1), got "
                             f"{self.max_missing_fraction}")
        if self.max_gap_samples < 0:
            raise ValueError(f"max_gap_samples must be >= 0, got {self.max_gap_samples}")


@dataclass
class MemsWindow:
    """An assembled window."""

    values_mv: NDArray[np.float64]
    """[C, n] the samples (mV), repaired ones included."""
    start_slot: int
    missing_samples: int
    """Samples (channel x slot) that were missing and were filled."""

    @property
    def repaired(self) -> bool:
        return self.missing_samples > 0


@dataclass
class MemsCounters:
    """What the receiver saw (the run's metrics carry them)."""

    datagrams: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    truncated: int = 0
    corrupted: int = 0
    stale_samples: int = 0
    overflow_samples: int = 0
    windows: int = 0
    windows_repaired: int = 0
    samples_repaired: int = 0
    windows_invalid: int = 0
    restarts: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f"mems_{k}": v for k, v in vars(self).items()}


@dataclass
class _SequenceTracker:
    last: int | None = None
    missing: set[int] = field(default_factory=set)
    recent: deque[int] = field(default_factory=lambda: deque(maxlen=4096))
    recent_set: set[int] = field(default_factory=set)

    def see(self, seq: int, counters: MemsCounters) -> bool | None:
        """Account for ``seq``: False for a duplicate, None for a restarted stream."""
        if self.last is not None and seq not in self.missing and seq not in self.recent_set:
            behind = (self.last - seq) % SEQUENCE_MOD
            if RESTART_BEHIND < behind < SEQUENCE_MOD // 2:
                return None
        if seq in self.recent_set:
            counters.duplicated += 1
            return False
        if len(self.recent) == self.recent.maxlen:
            self.recent_set.discard(self.recent[0])
        self.recent.append(seq)
        self.recent_set.add(seq)
        if self.last is None:
            self.last = seq
            return True
        if seq in self.missing:
            self.missing.discard(seq)
            counters.reordered += 1
            counters.dropped -= 1
            return True
        ahead = (seq - self.last) % SEQUENCE_MOD
        if 0 < ahead < SEQUENCE_MOD // 2:
            gap = ahead - 1
            counters.dropped += gap
            if gap <= 4096:
                self.missing.update((self.last + k) % SEQUENCE_MOD for k in range(1, ahead))
            if len(self.missing) > 8192:
                self.missing = set(sorted(self.missing)[-4096:])
            self.last = seq
        else:
            counters.reordered += 1  # behind and never seen: a late one
        return True


class MemsUdpReceiver:
    """Receives, validates and stores MEMS datagrams; assembles [16, n] windows.

    Args:
        transport: the bound UDP socket.
        channels: the channel count expected (C).
        sample_rate_hz: the scan rate.
        full_scale_mv: ADC full scale, to convert codes to mV.
        policy: the missing-sample rule.
        capacity_slots: samples kept (older slots are overwritten).
    """

    def __init__(self, transport: UdpTransport, *, channels: int = N_CHANNELS,
                 sample_rate_hz: float = SAMPLE_RATE_HZ, full_scale_mv: float = FULL_SCALE_MV,
                 policy: WindowPolicy | None = None, capacity_slots: int = 1 << 14) -> None:
        self.transport = transport
        self.channels = channels
        self.sample_rate_hz = sample_rate_hz
        self.full_scale_mv = full_scale_mv
        self.policy = policy if policy is not None else WindowPolicy()
        self.counters = MemsCounters()
        self._tracker = _SequenceTracker()
        self._cap = capacity_slots
        self._counts = np.zeros((channels, capacity_slots), dtype=np.int32)
        self._present = np.zeros((channels, capacity_slots), dtype=bool)
        self._slot_of = np.full(capacity_slots, -1, dtype=np.int64)
        self.latest_slot: int | None = None

    def slot_of(self, timestamp_us: int) -> int:
        return round(timestamp_us * self.sample_rate_hz / 1e6)

    def handle(self, data: bytes) -> Datagram | None:
        """Validate, count and store one datagram; None when it was discarded."""
        self.counters.datagrams += 1
        try:
            dgram = decode_datagram(data, self.channels)
        except DatagramError as error:
            if error.kind == "truncated":
                self.counters.truncated += 1
            else:
                self.counters.corrupted += 1
            LOG.warning("MEMS datagram discarded (%s): %s", error.kind, error)
            return None
        seen = self._tracker.see(dgram.sequence, self.counters)
        if seen is None:
            LOG.warning("MEMS stream restarted (sequence %d after %s): buffer cleared",
                        dgram.sequence, self._tracker.last)
            self.counters.restarts += 1
            self._tracker = _SequenceTracker()
            self._present[:] = False
            self._slot_of[:] = -1
            self.latest_slot = None
            self._tracker.see(dgram.sequence, self.counters)
        elif not seen:
            LOG.info("duplicated MEMS datagram %d ignored", dgram.sequence)
            return dgram
        stale = ~dgram.new
        if stale.any():
            self.counters.stale_samples += int(stale.sum())
            LOG.warning("%d stale samples (NEW clear) in datagram %d", int(stale.sum()),
                        dgram.sequence)
        self.counters.overflow_samples += int(dgram.overflow.sum())
        n = dgram.counts.shape[1]
        slots = self.slot_of(dgram.timestamp_us) + np.arange(n)
        idx = slots % self._cap
        fresh = self._slot_of[idx] != slots
        self._present[:, idx[fresh]] = False
        self._slot_of[idx] = slots
        self._counts[:, idx] = dgram.counts
        self._present[:, idx] |= dgram.new
        last = int(slots[-1])
        self.latest_slot = last if self.latest_slot is None else max(self.latest_slot, last)
        return dgram

    def poll(self, timeout_s: float = 0.0) -> int:
        """Handle every datagram waiting (the first may be waited for ``timeout_s``);
        returns how many were handled."""
        handled = 0
        data = self.transport.receive(timeout_s)
        while data is not None:
            self.handle(data)
            handled += 1
            data = self.transport.receive(0.0)
        return handled

    def wait_for_slot(self, slot: int, timeout_s: float) -> bool:
        """Receive until a sample at ``slot`` or later arrived, or ``timeout_s`` passed."""
        deadline = time.monotonic() + timeout_s
        while self.latest_slot is None or self.latest_slot < slot:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self.poll(min(remaining, 0.05))
        return True

    def next_slot(self, timeout_s: float) -> int:
        """The slot after the newest one received (waits for the stream to start)."""
        self.poll(0.0)
        if self.latest_slot is None and not self.wait_for_slot(-(2**62), timeout_s):
            raise MemsWindowError(f"no MEMS datagram arrived within {timeout_s} s on "
                                  f"{self.transport.address}; is the sensor (or the emulator)"
                                  f" sending there?")
        assert self.latest_slot is not None
        return self.latest_slot + 1

    def window(self, start_slot: int, n: int) -> MemsWindow:
        """The [C, n] window starting at ``start_slot``, repaired by the rule or refused.

        Raises:
            MemsWindowError: too much is missing (counted as ``windows_invalid``).
        """
        slots = start_slot + np.arange(n)
        idx = slots % self._cap
        present = self._present[:, idx] & (self._slot_of[idx] == slots)[None]  # [C, n]
        values = counts_to_mv(self._counts[:, idx], self.full_scale_mv)
        self.counters.windows += 1
        missing = int((~present).sum())
        if missing == 0:
            return MemsWindow(values, start_slot, 0)
        worst_fraction = float((~present).mean(axis=1).max())
        longest = max(_longest_run(~row) for row in present)
        if (worst_fraction > self.policy.max_missing_fraction
                or longest > self.policy.max_gap_samples):
            self.counters.windows_invalid += 1
            raise MemsWindowError(
                f"MEMS window at slot {start_slot} misses {missing} of {present.size} samples "
                f"(worst channel {worst_fraction:.0%}, longest gap {longest} samples); the rule "
                f"repairs at most {self.policy.max_missing_fraction:.0%} per channel and gaps "
                f"of {self.policy.max_gap_samples}. Counters: {self.counters.as_dict()}")
        positions = np.arange(n)
        for ch in range(self.channels):
            hole = ~present[ch]
            if hole.any():
                values[ch, hole] = np.interp(positions[hole], positions[~hole],
                                             values[ch, ~hole])
        self.counters.windows_repaired += 1
        self.counters.samples_repaired += missing
        LOG.warning("MEMS window at slot %d repaired: %d samples interpolated (longest gap %d)",
                    start_slot, missing, longest)
        return MemsWindow(values, start_slot, missing)

    def close(self) -> None:
        self.transport.close()


def _longest_run(mask: NDArray[np.bool_]) -> int:
    best = run = 0
    for value in mask:
        run = run + 1 if value else 0
        best = max(best, run)
    return best
