"""The controller codec against a scripted port, a peer that follows the Faulhaber manual,
``loop://`` and the emulator over a pty."""

from __future__ import annotations

import os
from typing import ClassVar

import pytest

from tactile_rl.envs.hardware.emulator import EmulatorConfig, FingerEmulator
from tactile_rl.envs.hardware.faults import FaultSpec
from tactile_rl.envs.hardware.motion import (
    CommandNotAvailableError,
    GarbageReplyError,
    InvalidParameterError,
    MotionTimeoutError,
    OvertemperatureError,
    RetryPolicy,
    SerialMotionController,
    UnknownCommandError,
    encode_command,
)
from tactile_rl.envs.hardware.transport import PortLostError, SerialTransport, UdpTransport


class ScriptedPort:
    """A transport that answers each written command with the next scripted reply
    (``b""``: a timeout; ``PortLostError``: the port goes away)."""

    def __init__(self, replies: list[bytes | type[Exception]]) -> None:
        self.replies = list(replies)
        self.written: list[bytes] = []
        self.timeout_s = 0.01

    def discard_input(self) -> None:
        pass

    def write(self, data: bytes) -> None:
        self.written.append(data)

    def read_line(self, terminator: bytes = b"\r\n") -> bytes:
        reply = self.replies.pop(0)
        if isinstance(reply, type):
            raise reply("scripted loss")
        return reply

    def close(self) -> None:
        pass


def controller(replies, attempts: int = 3) -> tuple[SerialMotionController, ScriptedPort]:
    port = ScriptedPort(replies)
    ctl = SerialMotionController(port, retry=RetryPolicy(timeout_s=0.01,  # type: ignore[arg-type]
                                                         max_attempts=attempts))
    return ctl, port


def test_encode_command():
    assert encode_command(1, "LA", -1200) == b"1LA-1200\r"
    assert encode_command(2, "POS") == b"2POS\r"
    assert encode_command(None, "DI") == b"DI\r"
    with pytest.raises(ValueError, match="upper-case"):
        encode_command(1, "la")


def test_command_set_on_the_wire():
    ctl, port = controller([b"OK\r\n"] * 8 + [b"-42\r\n", b"310\r\n", b"38\r\n", b"1\r\n"])
    ctl.enable(1)
    ctl.disable(2)
    ctl.set_current_limits(1, 300, 400)
    ctl.move_absolute(2, 5000)
    ctl.set_velocity(1, 3000)
    ctl.command(1, "ANSW", 2)
    assert ctl.position(1) == -42 and ctl.current_ma(2) == 310
    assert ctl.temperature_c(1) == 38 and ctl.status(1) == 1
    assert port.written == [b"1EN\r", b"2DI\r", b"1LCC300\r", b"1LPC400\r", b"2LA5000\r",
                            b"2M\r", b"1V3000\r", b"1ANSW2\r", b"1POS\r", b"2GRC\r", b"1TEM\r",
                            b"1OST\r"]


@pytest.mark.parametrize(("line", "error"), [(b"Unknown command", UnknownCommandError),
                                             (b"Invalid parameter", InvalidParameterError),
                                             (b"Command not available",
                                              CommandNotAvailableError),
                                             (b"Overtemperature - drive disabled",
                                              OvertemperatureError),
                                             (b"Overtemperature", OvertemperatureError),
                                             (b"OVERTEMPERATURE -- DRIVE DISABLED",
                                              OvertemperatureError)])
def test_error_replies_raise_named_errors_without_retry(line: bytes, error: type):
    ctl, port = controller([line + b"\r\n", b"OK\r\n"])
    with pytest.raises(error, match="1LA5"):
        ctl.move_absolute(1, 5)
    assert len(port.written) == 1 and ctl.counters.retries == 0
    assert sum(ctl.counters.error_replies.values()) == 1


class ManualPeer:
    """Two controllers on one bus that answer as the Faulhaber manual says (written from the
    manual, not from the driver): ``[node]COMMAND[argument]CR``, spaces ignored, any case; a
    query answers its value with CR LF; "If ANSW2 is set, you will receive an OK when the
    command has been successfully executed" (and nothing in ANSW0/ANSW1); an error answers
    one of the manual's lines. Power-on mode ``ANSW1``; ``answer_own_answ``: whether the ANSW
    command is confirmed by the mode it sets (the manual does not say)."""

    QUERIES: ClassVar[dict[str, int]] = {"POS": 98956, "GRC": 12, "TEM": 38, "OST": 1}
    SETTINGS: ClassVar[set[str]] = {"EN", "DI", "LCC", "LPC", "LA", "M", "V", "ANSW"}

    def __init__(self, answer_own_answ: bool = True, error: bytes | None = None) -> None:
        self.mode = {1: 1, 2: 1}
        self.answer_own_answ = answer_own_answ
        self.error = error  # answered to every setting command but ANSW
        self.transcript: list[tuple[bytes, bytes]] = []
        self._reply = b""
        self.timeout_s = 0.01

    def discard_input(self) -> None:
        self._reply = b""

    def write(self, data: bytes) -> None:
        assert data.endswith(b"\r")
        text = data[:-1].replace(b" ", b"").decode("ascii").upper()
        digits = len(text) - len(text.lstrip("0123456789"))
        node, rest = int(text[:digits]), text[digits:]
        name = rest.rstrip("-0123456789")
        arg = rest[len(name):]
        if name in self.QUERIES:
            reply = f"{self.QUERIES[name]}\r\n".encode()
        elif name not in self.SETTINGS:
            reply = b"Unknown command\r\n"
        elif self.error is not None and name != "ANSW":
            reply = self.error + b"\r\n"
        else:
            before = self.mode[node]
            if name == "ANSW":
                self.mode[node] = int(arg)
            confirm = self.mode[node] if self.answer_own_answ else before
            reply = b"OK\r\n" if confirm == 2 else b""
        self.transcript.append((data, reply))
        self._reply = reply

    def read_line(self, terminator: bytes = b"\r\n") -> bytes:
        reply, self._reply = self._reply, b""
        return reply

    def close(self) -> None:
        pass


@pytest.mark.parametrize("answer_own_answ", [True, False])
def test_session_against_the_manuals_confirmation_rule(answer_own_answ: bool):
    peer = ManualPeer(answer_own_answ)
    ctl = SerialMotionController(peer, retry=RetryPolicy(timeout_s=0.01))  # type: ignore[arg-type]
    ctl.open_session()
    ctl.set_current_limits(1, 300, 400)
    ctl.enable(1)
    ctl.move_absolute(1, 5000)
    assert ctl.position(1) == 98956
    assert ctl.disable_all() == []
    ok = b"OK\r\n"
    answ = ok if answer_own_answ else b""
    assert peer.transcript == [
        (b"1ANSW2\r", answ), (b"1POS\r", b"98956\r\n"), (b"2ANSW2\r", answ),
        (b"2POS\r", b"98956\r\n"), (b"1LCC300\r", ok), (b"1LPC400\r", ok), (b"1EN\r", ok),
        (b"1LA5000\r", ok), (b"1M\r", ok), (b"1POS\r", b"98956\r\n"), (b"1DI\r", ok),
        (b"2DI\r", ok)]
    assert ctl.counters.timeouts == 0 and ctl.counters.retries == 0


def test_a_setting_command_outside_answ2_is_silent_and_the_error_says_so():
    peer = ManualPeer()  # power-on ANSW1: a successful EN answers nothing
    ctl = SerialMotionController(peer, retry=RetryPolicy(timeout_s=0.01))  # type: ignore[arg-type]
    with pytest.raises(MotionTimeoutError, match="check the cable, power and baud rate"):
        ctl.enable(1)  # no session yet: nothing says the node is even there
    assert peer.transcript == [(b"1EN\r", b"")] * 3
    assert ctl.position(2) == 98956  # queries answer in every mode
    ctl.open_session()
    ctl.enable(1)
    peer.mode[1] = 1  # the controller restarts into its power-on mode mid-run
    with pytest.raises(MotionTimeoutError, match="OK only after ANSW2: was the controller "
                                                 "power-cycled"):
        ctl.enable(1)


@pytest.mark.parametrize(("line", "error", "counter"), [
    (b"Overtemperature - drive disabled", OvertemperatureError, "error_overtemperature"),
    (b"Command not available", CommandNotAvailableError, "error_command_not_available")])
def test_manual_error_lines_after_answ2(line: bytes, error: type, counter: str):
    peer = ManualPeer(error=line)
    ctl = SerialMotionController(peer, retry=RetryPolicy(timeout_s=0.01))  # type: ignore[arg-type]
    ctl.open_session()
    with pytest.raises(error, match=line.decode()):
        ctl.enable(2)
    assert peer.transcript[-1] == (b"2EN\r", line + b"\r\n")  # sent once: not retried
    assert ctl.counters.as_dict()[counter] == 1 and ctl.counters.garbage == 0


def test_a_timeout_is_retried():
    ctl, port = controller([b"", b"12\r\n"])
    assert ctl.position(2) == 12
    assert ctl.counters.timeouts == 1 and ctl.counters.retries == 1 and len(port.written) == 2


def test_timeouts_fail_after_the_limit():
    ctl, port = controller([b"", b"12", b"", b"OK\r\n"], attempts=3)  # b"12": partial line
    with pytest.raises(MotionTimeoutError, match="3 attempts"):
        ctl.position(1)
    assert ctl.counters.timeouts == 3 and len(port.written) == 3


def test_garbage_is_detected_retried_and_fails_after_the_limit():
    ctl, _ = controller([b"\xff\xfe\r\n", b"OK\r\n"])
    ctl.enable(1)
    assert ctl.counters.garbage == 1
    ctl, _ = controller([b"OK\r\n", b"12x\r\n"])  # OK to a query, a non-integer: garbage
    with pytest.raises(GarbageReplyError, match="2 attempts"):
        ctl = SerialMotionController(ScriptedPort([b"OK\r\n", b"12x\r\n"]),  # type: ignore[arg-type]
                                     retry=RetryPolicy(timeout_s=0.01, max_attempts=2))
        ctl.position(1)


def test_lost_port_is_not_retried_and_disable_all_tries_every_node():
    ctl, port = controller([PortLostError, PortLostError, PortLostError])
    with pytest.raises(PortLostError):
        ctl.enable(1)
    failures = ctl.disable_all()
    assert len(failures) == 2 and port.written[-2:] == [b"1DI\r", b"2DI\r"]
    assert ctl.counters.port_lost == 3


def test_loop_url_transport():
    port = SerialTransport("loop://", timeout_s=0.02)
    try:
        port.write(b"1POS\r\n")
        assert port.read_line() == b"1POS\r\n"
        assert port.read_line() == b""  # nothing more: a timeout
        ctl = SerialMotionController(port, retry=RetryPolicy(timeout_s=0.02, max_attempts=2))
        with pytest.raises(MotionTimeoutError):  # loop:// echoes "2POS\r": never a CR LF line
            ctl.position(2)
    finally:
        port.close()


@pytest.fixture
def emulator_port():
    sink = UdpTransport("127.0.0.1", 0)
    emulators: list[FingerEmulator] = []
    ports: list[SerialTransport] = []

    def make(faults: str = "", speed: float = 50.0) -> tuple[FingerEmulator, SerialTransport]:
        emu = FingerEmulator(EmulatorConfig(speed=speed, udp_target=sink.address,
                                            faults=FaultSpec.parse(faults))).start()
        port = SerialTransport(emu.serial_path, timeout_s=0.05)
        emulators.append(emu)
        ports.append(port)
        return emu, port

    yield make
    for port in ports:
        port.close()
    for emu in emulators:
        emu.stop()
    sink.close()


def test_pty_is_available():
    master, slave = os.openpty()  # fails loudly when the machine has no pseudo-terminals
    os.close(master)
    os.close(slave)


def test_commands_against_the_emulator(emulator_port):
    emu, port = emulator_port()
    ctl = SerialMotionController(port, retry=RetryPolicy(timeout_s=0.2))
    ctl.open_session()
    ctl.set_current_limits(1, 300, 400)
    ctl.enable(1)
    assert emu.enabled(1) and not emu.enabled(2)
    assert ctl.status(1) == 1 and ctl.temperature_c(2) == 38
    assert isinstance(ctl.position(2), int) and ctl.current_ma(2) == 0
    with pytest.raises(UnknownCommandError):
        ctl.command(1, "XYZ")
    with pytest.raises(InvalidParameterError):
        ctl.command(1, "LA")  # LA needs a value
    with pytest.raises(InvalidParameterError):
        ctl.command(1, "ANSW", 7)
    assert ctl.disable_all() == [] and not emu.enabled(1)


@pytest.mark.parametrize("kind", ["timeout", "garbage"])
def test_injected_serial_faults_are_counted(emulator_port, kind: str):
    emu, port = emulator_port(f"{kind}=0.25")
    # 0.5 s: a busy machine must not turn a slow real reply into an extra "timeout".
    ctl = SerialMotionController(port, retry=RetryPolicy(timeout_s=0.5, max_attempts=6))
    for _ in range(30):
        ctl.position(1)
    injected = emu.injected.counts[kind]
    assert injected > 3
    seen = ctl.counters.timeouts if kind == "timeout" else ctl.counters.garbage
    assert seen == injected and ctl.counters.retries == injected


def test_injected_overtemperature_raises(emulator_port):
    emu, port = emulator_port("overtemp=1.0")
    ctl = SerialMotionController(port, retry=RetryPolicy(timeout_s=0.2))
    ctl.command(1, "ANSW", 2)  # the fault fires here; ANSW itself is still answered
    with pytest.raises(OvertemperatureError, match="Overtemperature - drive disabled"):
        ctl.enable(1)
    assert emu.injected.counts["overtemp"] >= 1 and not emu.enabled(1)
    assert ctl.temperature_c(1) == 85
    ctl.disable(1)  # DI is still accepted, so the way out works


def test_injected_lost_port_raises(emulator_port):
    emu, port = emulator_port("lose_port=3")
    ctl = SerialMotionController(port, retry=RetryPolicy(timeout_s=0.1))
    ctl.command(1, "ANSW", 2)
    ctl.enable(1)
    with pytest.raises(PortLostError, match="lost"):
        for _ in range(3):  # the third command closes the port; its reply never comes
            ctl.position(1)
    assert emu.injected.counts["lose_port"] == 1 and ctl.counters.port_lost == 1


def test_the_emulator_follows_the_manual():
    sink = UdpTransport("127.0.0.1", 0)
    emu = FingerEmulator(EmulatorConfig(udp_target=sink.address))
    try:
        assert emu.handle_line(b"1EN") is None  # power-on ANSW0: a success answers nothing
        assert emu.handle_line(b"1ANSW1") is None
        assert emu.handle_line(b"1POS") == f"{emu.counts(1)}\r\n".encode()
        assert emu.handle_line(b"1ANSW2") == b"OK\r\n"
        assert emu.handle_line(b"1 la 100") == b"OK\r\n"  # spaces and case do not matter
        assert emu.handle_line(b"2M") == b"Command not available\r\n"  # node 2 is disabled
        assert emu.handle_line(b"1FOO") == b"Unknown command\r\n"
        emu.overtemperature = True
        assert emu.handle_line(b"1EN") == b"Overtemperature - drive disabled\r\n"
        status = decode_status(emu.next_datagram())
        assert status == [0x80 | chid for chid in range(0x08, 0x18)]  # AIN0..AIN15
    finally:
        emu.stop()
        sink.close()


def decode_status(datagram: bytes) -> list[int]:
    """The status bytes of a datagram's first scan (offset 20, every 4th byte)."""
    return [datagram[20 + 4 * ch] & 0xDF for ch in range(16)]  # SUPPLY (bit 5) masked
