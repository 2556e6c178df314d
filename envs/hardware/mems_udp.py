"""``MemsUdpReceiver``: the MEMS datagram codec and the window assembler
(docs/design.md#mems-datagram).

Datagram layout (big-endian)::

    offset size    field
    0      4       magic b"MEMS"
    4      1       version = 1
    5      1       channels C (16)
    6      2       scans N in this datagram
    8      4       sequence number (u32, +1 per datagram, wraps at 2**32)
    12     8       timestamp of the first scan, microseconds (u64)
    20     N*C*4   scans, channel-major within a scan: an ADS1258 status byte
                   (bit 7 NEW, bit 6 OVF, bit 5 SUPPLY, bits 4..0 CHID) then the
                   sample as 3 bytes of signed 24-bit two's complement

CHID is the ADS1258's own channel ID, not a position: DIFF0..DIFF7 are 0x00..0x07, the
single-ended inputs AIN0..AIN15 are 0x08..0x17 (0x18..0x1D the internal monitors). The map
from CHID to channel is configuration (:func:`parse_chid_map`, ``--chid-map``); the default
is the finger's wiring, the 16 single-ended inputs in order (:data:`SINGLE_ENDED_CHIDS`).

Validation (each failure discards the datagram and is counted and logged): shorter than
its header or than ``20 + N*C*4`` -> *truncated*; wrong magic, version or channel count,
``N == 0``, longer than ``20 + N*C*4``, or a CHID that is not the channel's -> *corrupted*
(channels are never mixed). When datagrams keep arriving whose CHIDs are consistent but not
the configured map's, the receiver says so in one line (:attr:`MemsUdpReceiver.chid_diagnosis`:
"every datagram carries CHIDs 0x08..0x17; expected 0x00..0x0F: ... see --chid-map") rather
than as a stream of discards. The format has no checksum, so a flipped bit inside a sample
value cannot be detected; every structural field is checked. A sample whose NEW bit is clear
is stale: it is not used (counted as ``stale_samples``, the sample is missing). OVF samples
are kept (the value is the clipped one) and counted; SUPPLY (the ADC's supply out of range)
samples are kept and counted.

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
any other window is *invalid*: it is returned with ``valid`` False and NaN at every missing
sample (counted as ``windows_invalid``). Nothing is filled silently.

Link rule (:class:`WindowPolicy`): a lost window is not a fault, but a failing link is: more
than ``max_invalid_windows`` invalid windows among the last ``recent_windows`` raises
:class:`MemsLinkError` with the counts, and so does a window during which no datagram was
accepted at all (:meth:`MemsUdpReceiver.silence_error`).
"""

from __future__ import annotations

import logging
import struct
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tactile_rl.envs.hardware.link import (
    DIFFERENTIAL_CHIDS,
    N_CHANNELS,
    SINGLE_ENDED_CHIDS,
    describe_chids,
)
from tactile_rl.envs.hardware.transport import UdpTransport

LOG = logging.getLogger(__name__)
MAGIC = b"MEMS"
VERSION = 1
HEADER = struct.Struct(">4sBBHIQ")
HEADER_BYTES = HEADER.size  # 20
BYTES_PER_SAMPLE = 4
STATUS_NEW = 0x80
STATUS_OVF = 0x40
STATUS_SUPPLY = 0x20
CHID_MASK = 0x1F
SAMPLE_MIN = -(2**23)
SAMPLE_MAX = 2**23 - 1
SEQUENCE_MOD = 2**32
RESTART_BEHIND = 4096
"""A sequence number this far behind the last one (and never seen) means the sender
restarted: the receiver starts over (counted as ``restarts``)."""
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


class ChidMismatchError(CorruptedDatagramError):
    """A datagram's CHIDs are not the configured map's; ``observed`` holds its CHIDs per
    position when every scan carries the same ones (a consistent other wiring), else None."""

    def __init__(self, message: str, observed: tuple[int, ...] | None) -> None:
        super().__init__(message)
        self.observed = observed


class MemsWindowError(RuntimeError):
    """The MEMS link failed (the base of the receiver's faults)."""


class MemsLinkError(MemsWindowError):
    """The MEMS link is failing: too many invalid windows lately, or no datagram at all."""


def _default_chids(channels: int) -> tuple[int, ...]:
    if channels > len(SINGLE_ENDED_CHIDS):
        raise ValueError(f"{channels} channels need an explicit CHID map (chids=...)")
    return SINGLE_ENDED_CHIDS[:channels]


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
    supply: NDArray[np.bool_]
    """[C, N] the SUPPLY bits."""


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
                    chids: tuple[int, ...] | None = None,
                    supply: NDArray[np.bool_] | None = None) -> bytes:
    """The bytes of one datagram.

    Args:
        sequence: sequence number, reduced mod 2**32.
        timestamp_us: timestamp of the first scan (us, >= 0).
        counts: [C, N] samples in ADC codes (-2**23 .. 2**23 - 1).
        new: [C, N] NEW bits (default: all set).
        overflow: [C, N] OVF bits (default: none).
        chids: the CHID of each channel (default: the single-ended inputs, 0x08 + index).
        supply: [C, N] SUPPLY bits (default: none).
    """
    counts = np.asarray(counts)
    if counts.ndim != 2 or counts.shape[1] == 0:
        raise ValueError(f"counts must be [channels, scans >= 1], got {counts.shape}")
    if counts.min() < SAMPLE_MIN or counts.max() > SAMPLE_MAX:
        raise ValueError("counts must fit signed 24 bits")
    if timestamp_us < 0:
        raise ValueError(f"timestamp_us must be >= 0, got {timestamp_us}")
    c, n = counts.shape
    chid = np.asarray(_default_chids(c) if chids is None else chids)
    status = (chid[:, None] & CHID_MASK).astype(np.uint8) * np.ones((1, n), dtype=np.uint8)
    status |= np.where(np.ones_like(counts, dtype=bool) if new is None else new,
                       STATUS_NEW, 0).astype(np.uint8)
    if overflow is not None:
        status |= np.where(overflow, STATUS_OVF, 0).astype(np.uint8)
    if supply is not None:
        status |= np.where(supply, STATUS_SUPPLY, 0).astype(np.uint8)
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

    Args:
        data: the datagram's bytes.
        channels: the channel count expected.
        chids: the CHID of each channel (default: the single-ended inputs).

    Raises:
        TruncatedDatagramError, CorruptedDatagramError (ChidMismatchError): what was wrong.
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
    want = np.asarray(_default_chids(c) if chids is None else chids)
    got = status & CHID_MASK
    bad = np.argwhere(got != want[:, None])
    if len(bad):
        ch, scan = (int(v) for v in bad[0])
        consistent = bool((got == got[:, :1]).all())
        raise ChidMismatchError(
            f"CHID mismatch: scan {scan} position {ch} carries CHID 0x{int(got[ch, scan]):02X}, "
            f"expected 0x{int(want[ch]):02X} ({len(bad)} mismatches; datagram discarded)",
            tuple(int(v) for v in got[:, 0]) if consistent else None)
    raw = ((body[:, :, 1].astype(np.int32) << 16) | (body[:, :, 2].astype(np.int32) << 8)
           | body[:, :, 3].astype(np.int32)).T
    counts = raw - ((raw & 0x800000) << 1)  # 24-bit two's complement
    return Datagram(sequence=int(sequence), timestamp_us=int(timestamp_us),
                    counts=counts.astype(np.int32), new=(status & STATUS_NEW) != 0,
                    overflow=(status & STATUS_OVF) != 0, supply=(status & STATUS_SUPPLY) != 0)


@dataclass(frozen=True)
class WindowPolicy:
    """The missing-sample rule of a window (module doc)."""

    max_missing_fraction: float = 0.2
    """Largest share of a channel's samples that may be repaired (0.2 of 125: two lost
    datagrams of 10 scans, or one of 25)."""
    max_gap_samples: int = 25
    """Longest run of missing samples in one channel that may be repaired (25: 66 ms)."""
    recent_windows: int = 20
    """How many of the latest windows the link rule looks at."""
    max_invalid_windows: int = 10
    """The link is failing (the run stops) when more of the ``recent_windows`` latest windows
    than this are invalid (10 of 20: far beyond what a 5% datagram loss gives)."""

    def __post_init__(self) -> None:
        if self.recent_windows < 1 or not 0 <= self.max_invalid_windows < self.recent_windows:
            raise ValueError(f"need recent_windows >= 1 and 0 <= max_invalid_windows < "
                             f"recent_windows, got {self.recent_windows} and "
                             f"{self.max_invalid_windows}")
        if not 0.0 <= self.max_missing_fraction < 1.0:
            raise ValueError(f"max_missing_fraction must be in [0, 1), got "
                             f"{self.max_missing_fraction}")
        if self.max_gap_samples < 0:
            raise ValueError(f"max_gap_samples must be >= 0, got {self.max_gap_samples}")


@dataclass
class MemsWindow:
    """An assembled window."""

    values_mv: NDArray[np.float64]
    """[C, n] the samples (mV), repaired ones included; NaN where missing in an invalid one."""
    start_slot: int
    missing_samples: int
    """Samples (channel x slot) that were missing (filled, unless the window is invalid)."""
    valid: bool = True
    """False: too much was missing for the repair rule; the window must not be used."""

    @property
    def repaired(self) -> bool:
        return self.valid and self.missing_samples > 0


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
    supply_samples: int = 0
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
        policy: the missing-sample and link rules.
        capacity_slots: samples kept (older slots are overwritten).
        chids: the CHID of each channel (default: the single-ended inputs 0x08..0x17).
    """

    CHID_DIAGNOSIS_AFTER = 3
    """Consecutive datagrams with the same foreign CHIDs (and none accepted) that make the
    :attr:`chid_diagnosis`."""

    def __init__(self, transport: UdpTransport, *, channels: int = N_CHANNELS,
                 sample_rate_hz: float = SAMPLE_RATE_HZ, full_scale_mv: float = FULL_SCALE_MV,
                 policy: WindowPolicy | None = None, capacity_slots: int = 1 << 14,
                 chids: tuple[int, ...] | None = None) -> None:
        self.transport = transport
        self.channels = channels
        self.chids = _default_chids(channels) if chids is None else tuple(chids)
        if len(self.chids) != channels:
            raise ValueError(f"{len(self.chids)} CHIDs for {channels} channels")
        self.chid_diagnosis: str | None = None
        """One line when the stream's CHIDs are consistently another map's, else None."""
        self._foreign: tuple[tuple[int, ...] | None, int] = (None, 0)
        self.last_accepted_s: float | None = None
        """``time.monotonic()`` when the last datagram was accepted."""

        self.sample_rate_hz = sample_rate_hz
        self.full_scale_mv = full_scale_mv
        self.policy = policy if policy is not None else WindowPolicy()
        self._recent_valid: deque[bool] = deque(maxlen=self.policy.recent_windows)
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
            dgram = decode_datagram(data, self.channels, self.chids)
        except DatagramError as error:
            if error.kind == "truncated":
                self.counters.truncated += 1
            else:
                self.counters.corrupted += 1
            LOG.warning("MEMS datagram discarded (%s): %s", error.kind, error)
            if isinstance(error, ChidMismatchError):
                self._note_foreign(error.observed)
            return None
        self._foreign = (None, 0)
        self.chid_diagnosis = None
        self.last_accepted_s = time.monotonic()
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
        supply = int(dgram.supply.sum())
        if supply:
            self.counters.supply_samples += supply
            LOG.warning("%d samples flagged SUPPLY (ADC supply out of range) in datagram %d",
                        supply, dgram.sequence)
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

    def _note_foreign(self, observed: tuple[int, ...] | None) -> None:
        """Count consecutive datagrams with the same foreign CHIDs; diagnose after a few."""
        pattern, count = self._foreign
        count = count + 1 if observed is not None and observed == pattern else 1
        self._foreign = (observed, count)
        if observed is None or count < self.CHID_DIAGNOSIS_AFTER or self.chid_diagnosis:
            return
        if observed == SINGLE_ENDED_CHIDS[:len(observed)]:
            hint = "is the board wired single-ended?"
        elif observed == tuple(range(len(observed))):
            hint = "does the sender number the channels by position, not by ADS1258 CHID?"
        elif set(observed) <= set(DIFFERENTIAL_CHIDS):
            hint = "is the board wired differentially?"
        else:
            hint = "is the board wired as the map says?"
        self.chid_diagnosis = (f"every datagram carries CHIDs {describe_chids(observed)}; "
                               f"expected {describe_chids(self.chids)}: {hint} see --chid-map")
        LOG.error("MEMS stream: %s", self.chid_diagnosis)

    def silence_error(self, waited_s: float) -> MemsLinkError:
        """The fault of a wait of ``waited_s`` in which no datagram was accepted."""
        what = (self.chid_diagnosis if self.chid_diagnosis is not None else
                f"is the sensor (or the emulator) sending there? counters: "
                f"{_nonzero(self.counters.as_dict())}")
        return MemsLinkError(f"no MEMS datagram accepted within {waited_s:g} s on "
                             f"{self.transport.address}; {what}")

    def check(self, duration_s: float) -> str:
        """Listen for ``duration_s`` and summarise the stream (a bring-up check).

        Raises:
            MemsLinkError: no datagram was accepted (the CHID diagnosis when that is why).
        """
        before = dict(self.counters.as_dict())
        deadline = time.monotonic() + duration_s
        while (remaining := deadline - time.monotonic()) > 0:
            self.poll(min(remaining, 0.05))
        seen = {k: v - before[k] for k, v in self.counters.as_dict().items()}
        accepted = seen["mems_datagrams"] - seen["mems_truncated"] - seen["mems_corrupted"]
        if accepted <= 0:
            raise self.silence_error(duration_s)
        return (f"{accepted} datagrams accepted in {duration_s:g} s on {self.transport.address}"
                f" (CHIDs {describe_chids(self.chids)}; {_nonzero(seen)})")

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
            raise self.silence_error(timeout_s)
        assert self.latest_slot is not None
        return self.latest_slot + 1

    def window(self, start_slot: int, n: int) -> MemsWindow:
        """The [C, n] window starting at ``start_slot``: complete, repaired by the rule, or
        invalid (NaN where missing, counted as ``windows_invalid``).

        Raises:
            MemsLinkError: the link rule (module doc) says the link is failing.
        """
        slots = start_slot + np.arange(n)
        idx = slots % self._cap
        present = self._present[:, idx] & (self._slot_of[idx] == slots)[None]  # [C, n]
        values = counts_to_mv(self._counts[:, idx], self.full_scale_mv)
        self.counters.windows += 1
        missing = int((~present).sum())
        if missing == 0:
            self._recent_valid.append(True)
            return MemsWindow(values, start_slot, 0)
        worst_fraction = float((~present).mean(axis=1).max())
        longest = max(_longest_run(~row) for row in present)
        if (worst_fraction > self.policy.max_missing_fraction
                or longest > self.policy.max_gap_samples):
            self.counters.windows_invalid += 1
            self._recent_valid.append(False)
            LOG.warning("MEMS window at slot %d invalid: misses %d of %d samples (worst channel "
                        "%.0f%%, longest gap %d samples; the rule repairs at most %.0f%% per "
                        "channel and gaps of %d)", start_slot, missing, present.size,
                        100 * worst_fraction, longest, 100 * self.policy.max_missing_fraction,
                        self.policy.max_gap_samples)
            self._check_link()
            values[~present] = np.nan
            return MemsWindow(values, start_slot, missing, valid=False)
        positions = np.arange(n)
        for ch in range(self.channels):
            hole = ~present[ch]
            if hole.any():
                values[ch, hole] = np.interp(positions[hole], positions[~hole],
                                             values[ch, ~hole])
        self._recent_valid.append(True)
        self.counters.windows_repaired += 1
        self.counters.samples_repaired += missing
        LOG.warning("MEMS window at slot %d repaired: %d samples interpolated (longest gap %d)",
                    start_slot, missing, longest)
        return MemsWindow(values, start_slot, missing)

    def _check_link(self) -> None:
        invalid = self._recent_valid.count(False)
        if invalid > self.policy.max_invalid_windows:
            raise MemsLinkError(
                f"the MEMS link is failing: {invalid} of the last {len(self._recent_valid)} "
                f"windows invalid (the rule allows {self.policy.max_invalid_windows} of "
                f"{self.policy.recent_windows}); counters: {_nonzero(self.counters.as_dict())}")

    def close(self) -> None:
        self.transport.close()


def _nonzero(counters: dict[str, int]) -> str:
    return " ".join(f"{k}={v}" for k, v in counters.items() if v) or "none"


def _longest_run(mask: NDArray[np.bool_]) -> int:
    best = run = 0
    for value in mask:
        run = run + 1 if value else 0
        best = max(best, run)
    return best
