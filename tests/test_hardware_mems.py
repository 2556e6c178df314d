"""The MEMS datagram codec and receiver on hand-made bytes, and against the fault injector.

The hand-made datagrams follow the ADS1258 datasheet's status byte (bit 7 NEW, bit 6 OVF,
bit 5 SUPPLY, bits 4..0 CHID) with the channel IDs it gives the single-ended inputs:
AIN0..AIN15 are CHID 0x08..0x17 (the differential DIFF0..7 are 0x00..0x07)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from tactile_rl.envs.hardware.faults import (
    DATAGRAM_FAULTS,
    DatagramFaultInjector,
    FaultSpec,
    InjectedFaults,
)
from tactile_rl.envs.hardware.link import parse_chid_map
from tactile_rl.envs.hardware.mems_udp import (
    CorruptedDatagramError,
    MemsLinkError,
    MemsUdpReceiver,
    MemsWindowError,
    TruncatedDatagramError,
    WindowPolicy,
    counts_to_mv,
    decode_datagram,
    encode_datagram,
    mv_to_counts,
)
from tactile_rl.envs.hardware.transport import UdpTransport

C = 16


AIN = [0x08 + ch for ch in range(C)]
"""The ADS1258's CHID of single-ended input AINch (datasheet): 0x08..0x17."""


def hand_made(sequence: int = 7, timestamp_us: int = 2**40 + 3, scans: int = 2,
              sample: bytes = b"\xff\xff\xfe", status_of=lambda ch: 0x80 | AIN[ch]) -> bytes:
    header = b"MEMS" + bytes([1, C]) + struct.pack(">HIQ", scans, sequence, timestamp_us)
    body = b"".join(bytes([status_of(ch)]) + sample for _ in range(scans) for ch in range(C))
    return header + body


class _Sink:
    """A transport stand-in for the receiver (it only calls receive/close/address)."""

    address = ("127.0.0.1", 0)

    def receive(self, timeout_s: float) -> bytes | None:
        return None

    def close(self) -> None:
        pass


def receiver(**kwargs) -> MemsUdpReceiver:
    return MemsUdpReceiver(_Sink(), **kwargs)  # type: ignore[arg-type]


def test_hand_made_datagram_decodes_every_field():
    dgram = decode_datagram(hand_made())
    assert dgram.sequence == 7 and dgram.timestamp_us == 2**40 + 3
    assert dgram.counts.shape == (C, 2)
    assert (dgram.counts == -2).all() and dgram.new.all() and not dgram.overflow.any()


@pytest.mark.parametrize(("raw", "value"), [
    (b"\x80\x00\x00", -(2**23)), (b"\x7f\xff\xff", 2**23 - 1), (b"\xff\xff\xff", -1),
    (b"\x00\x00\x01", 1)])
def test_24_bit_twos_complement(raw: bytes, value: int):
    assert int(decode_datagram(hand_made(sample=raw)).counts[3, 1]) == value


def test_round_trip_every_field():
    rng = np.random.default_rng(0)
    counts = rng.integers(-(2**23), 2**23, size=(C, 25))
    new = rng.random((C, 25)) < 0.9
    overflow = rng.random((C, 25)) < 0.1
    data = encode_datagram(2**32 - 1, 123456789, counts, new=new, overflow=overflow)
    assert len(data) == 20 + 25 * C * 4
    dgram = decode_datagram(data)
    assert dgram.sequence == 2**32 - 1 and dgram.timestamp_us == 123456789
    np.testing.assert_array_equal(dgram.counts, counts)
    np.testing.assert_array_equal(dgram.new, new)
    np.testing.assert_array_equal(dgram.overflow, overflow)


def test_mv_counts_conversion_and_overflow():
    codes, over = mv_to_counts(np.array([0.0, 1.0, -2500.0, 3000.0]))
    assert list(over) == [False, False, False, True]
    np.testing.assert_allclose(counts_to_mv(codes)[:3], [0.0, 1.0, -2500.0], atol=1e-3)


@pytest.mark.parametrize(("data", "error", "words"), [
    (hand_made()[:19], TruncatedDatagramError, "header"),
    (hand_made()[:-1], TruncatedDatagramError, "need"),
    (hand_made() + b"\x00", CorruptedDatagramError, "exactly"),
    (b"MEMX" + hand_made()[4:], CorruptedDatagramError, "magic"),
    (hand_made()[:4] + b"\x02" + hand_made()[5:], CorruptedDatagramError, "version"),
    (hand_made()[:5] + b"\x08" + hand_made()[6:], CorruptedDatagramError, "channels"),
    (hand_made(scans=0), CorruptedDatagramError, "0 scans"),
    (hand_made(status_of=lambda ch: 0x80 | (AIN[ch] ^ 1)), CorruptedDatagramError, "CHID"),
])
def test_malformed_datagrams_are_named(data: bytes, error: type, words: str):
    with pytest.raises(error, match=words):
        decode_datagram(data)


def test_chid_mismatch_is_counted_and_never_stored():
    rx = receiver()
    good = hand_made(sequence=1, timestamp_us=0)
    swapped = hand_made(sequence=2, timestamp_us=round(2 * 1e6 / 380),
                        status_of=lambda ch: 0x80 | AIN[15 - ch])
    rx.handle(good)
    assert rx.handle(swapped) is None
    assert rx.counters.corrupted == 1
    assert rx.latest_slot == 1  # the swapped scans were not stored


def test_hand_made_bytes_with_ads1258_chids():
    # Scan 0: AIN0 = +1 (NEW), AIN1 = -1 (NEW|OVF), AIN2 = 0x123456 (NEW|SUPPLY), the rest 0.
    header = b"MEMS\x01\x10" + b"\x00\x01" + b"\x00\x00\x00\x05" + b"\x00" * 7 + b"\x10"
    scan = (b"\x88\x00\x00\x01" + b"\xc9\xff\xff\xff" + b"\xaa\x12\x34\x56"
            + b"".join(bytes([0x80 | chid, 0, 0, 0]) for chid in range(0x0B, 0x18)))
    dgram = decode_datagram(header + scan)
    assert dgram.sequence == 5 and dgram.timestamp_us == 16
    assert dgram.counts[:3, 0].tolist() == [1, -1, 0x123456]
    assert dgram.overflow[:, 0].tolist() == [False, True] + [False] * 14
    assert dgram.supply[:, 0].tolist() == [False, False, True] + [False] * 13
    rx = receiver()
    rx.handle(header + scan)
    assert rx.counters.supply_samples == 1 and rx.counters.overflow_samples == 1


def test_a_stream_numbered_by_position_is_diagnosed_in_one_line(caplog):
    rx = receiver()  # the default map: the single-ended inputs 0x08..0x17
    by_position = [hand_made(sequence=k, timestamp_us=0, status_of=lambda ch: 0x80 | ch)
                   for k in range(3)]
    for data in by_position:
        assert rx.handle(data) is None
    assert rx.chid_diagnosis == ("every datagram carries CHIDs 0x00..0x0F; expected "
                                 "0x08..0x17: does the sender number the channels by position, "
                                 "not by ADS1258 CHID? see --chid-map")
    with pytest.raises(MemsLinkError, match=r"expected 0x08\.\.0x17.*see --chid-map"):
        rx.next_slot(0.01)
    assert sum("see --chid-map" in r.message for r in caplog.records) == 1
    positional = receiver(chids=parse_chid_map("0..15"))  # the map that stream needs
    assert positional.handle(by_position[0]) is not None


def test_a_receiver_mapped_by_position_names_the_single_ended_wiring():
    rx = receiver(chids=parse_chid_map("0x00..0x0f"))
    for k in range(3):
        rx.handle(hand_made(sequence=k))
    assert rx.chid_diagnosis is not None
    assert rx.chid_diagnosis.startswith("every datagram carries CHIDs 0x08..0x17; expected "
                                        "0x00..0x0F: is the board wired single-ended?")


@pytest.mark.parametrize(("text", "words"), [
    ("differential", "gives 8 channels"), ("0..14", "gives 15"), ("8,8" + ",9" * 14, "distinct"),
    ("0x20..0x2f", "0x00..0x1D"), ("AIN", "single-ended, differential")])
def test_bad_chid_maps_are_named(text: str, words: str):
    with pytest.raises(ValueError, match=f"--chid-map.*{words}"):
        parse_chid_map(text)


def test_stale_and_overflow_samples():
    rx = receiver(policy=WindowPolicy(max_missing_fraction=0.5))
    counts = np.zeros((C, 4), dtype=np.int64)
    new = np.ones((C, 4), dtype=bool)
    new[5, 2] = False
    overflow = np.zeros((C, 4), dtype=bool)
    overflow[0, 0] = True
    rx.handle(encode_datagram(0, 0, counts, new=new, overflow=overflow))
    assert rx.counters.stale_samples == 1 and rx.counters.overflow_samples == 1
    window = rx.window(0, 4)  # the stale sample is missing: repaired and marked
    assert window.repaired and window.missing_samples == 1


def stream(n_datagrams: int, scans: int = 5, first_sequence: int = 0) -> list[bytes]:
    out = []
    for k in range(n_datagrams):
        counts = np.tile(np.arange(k * scans, (k + 1) * scans), (C, 1)) * 100
        out.append(encode_datagram(first_sequence + k, round(k * scans * 1e6 / 380), counts))
    return out


def test_sequence_wrap_is_not_a_gap():
    rx = receiver()
    for data in stream(6, first_sequence=2**32 - 3):
        rx.handle(data)
    c = rx.counters
    assert (c.dropped, c.duplicated, c.reordered) == (0, 0, 0)
    assert c.datagrams == 6


def test_drop_duplicate_reorder_counted():
    data = stream(10)
    rx = receiver()
    for k in (0, 1, 3, 2, 2, 4, 6, 7, 8, 9):  # 2 and 3 swapped, 2 again, 5 lost
        rx.handle(data[k])
    c = rx.counters
    assert (c.dropped, c.duplicated, c.reordered) == (1, 1, 1)


def test_window_with_a_gap_is_repaired_and_marked():
    data = stream(10)
    rx = receiver(policy=WindowPolicy(max_missing_fraction=0.2, max_gap_samples=5))
    for k, d in enumerate(data):
        if k != 4:
            rx.handle(d)
    window = rx.window(0, 50)
    assert window.repaired and window.missing_samples == 5 * C
    expected = counts_to_mv(np.arange(50) * 100)  # the signal is a ramp: interpolation is exact
    np.testing.assert_allclose(window.values_mv[3], expected)
    assert rx.counters.windows_repaired == 1 and rx.counters.samples_repaired == 5 * C


def test_window_with_too_much_missing_is_invalid_never_filled():
    data = stream(10)
    rx = receiver(policy=WindowPolicy(max_missing_fraction=0.2, max_gap_samples=5))
    for k, d in enumerate(data):
        if k not in (4, 5):
            rx.handle(d)
    window = rx.window(0, 50)
    assert not window.valid and not window.repaired and window.missing_samples == 10 * C
    assert np.isnan(window.values_mv[:, 20:30]).all()  # datagrams 4 and 5: nothing invented
    np.testing.assert_allclose(window.values_mv[3, :20], counts_to_mv(np.arange(20) * 100))
    assert rx.counters.windows_invalid == 1 and rx.counters.samples_repaired == 0


def test_the_link_rule_stops_on_more_invalid_windows_than_allowed():
    rx = receiver(policy=WindowPolicy(recent_windows=4, max_invalid_windows=2))
    for data in stream(2):  # slots 0..9; every later window is empty
        rx.handle(data)
    outcomes = [rx.window(0, 10).valid, rx.window(100, 10).valid, rx.window(0, 10).valid,
                rx.window(200, 10).valid]
    assert outcomes == [True, False, True, False]  # 2 of the last 4: still allowed
    with pytest.raises(MemsLinkError, match=r"3 of the last 4 windows invalid.*allows 2 of 4"):
        rx.window(300, 10)


@pytest.mark.parametrize("kind", DATAGRAM_FAULTS)
def test_every_injected_datagram_fault_is_detected(kind: str):
    injected = InjectedFaults()
    spec = FaultSpec(**{kind: 0.2})
    injector = DatagramFaultInjector(spec, np.random.default_rng(3), injected)
    rx = receiver()
    data = stream(302, scans=2)
    rx.handle(data[0])  # the stream's first datagram defines where it starts
    for produced in data[1:-1]:
        for sent in injector.apply(produced):
            rx.handle(sent)
    for sent in [*injector.flush(), data[-1]]:  # a clean last one closes the sequence
        rx.handle(sent)
    n = injected.counts
    assert n[kind] > 20
    c = rx.counters
    assert c.duplicated == n["duplicate"] and c.reordered == n["reorder"]
    assert c.truncated == n["truncate"] and c.corrupted == n["corrupt"]
    # A discarded datagram leaves a sequence gap too: dropped counts every missing one.
    assert c.dropped == n["drop"] + n["truncate"] + n["corrupt"]


def test_udp_loopback_transport_round_trip():
    rx_socket = UdpTransport("127.0.0.1", 0)
    tx_socket = UdpTransport("127.0.0.1", 0)
    try:
        rx = MemsUdpReceiver(rx_socket)
        for data in stream(3):
            tx_socket.send_to(data, rx_socket.address)
        assert rx.wait_for_slot(14, timeout_s=2.0)
        assert rx.counters.datagrams == 3 and rx.next_slot(0.1) == 15
        assert rx_socket.receive(0.0) is None
    finally:
        rx_socket.close()
        tx_socket.close()


def test_no_stream_says_so():
    rx = receiver()
    with pytest.raises(MemsWindowError, match="no MEMS datagram"):
        rx.next_slot(0.01)


def test_a_restarted_stream_starts_over():
    rx = receiver()
    late = stream(3, first_sequence=100_000)
    for data in stream(3, first_sequence=200_000)[:2]:
        rx.handle(data)
    rx.handle(late[0])  # far behind: the sender restarted
    assert rx.counters.restarts == 1 and rx.counters.reordered == 0
    assert rx.latest_slot == 4  # only the new stream's samples are kept
    rx.handle(late[1])
    assert rx.counters.dropped == 0 and rx.next_slot(0.0) == 10
