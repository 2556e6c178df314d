"""FingerHardwareEnv end to end against the emulator (pty + loopback UDP), with faults."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from tactile_rl.envs.finger.env import SimulatedFingerEnv
from tactile_rl.envs.hardware.calibration import (
    CalibrationSettings,
    EncoderCalibration,
    calibrate_encoders,
)
from tactile_rl.envs.hardware.emulator import EmulatorConfig, FingerEmulator
from tactile_rl.envs.hardware.env import FingerHardwareEnv, HardwareConfig, LinksDownError
from tactile_rl.envs.hardware.faults import FaultSpec
from tactile_rl.envs.hardware.mems_udp import (
    MemsLinkError,
    MemsUdpReceiver,
    WindowPolicy,
    decode_datagram,
)
from tactile_rl.envs.hardware.motion import (
    OvertemperatureError,
    RetryPolicy,
    SerialMotionController,
)
from tactile_rl.envs.hardware.transport import PortLostError, SerialTransport, UdpTransport

ROOT = Path(__file__).resolve().parents[1]
SPEED = 20.0
CALIBRATION = EncoderCalibration(1000, 13000, -100, 6000)
"""Close to what the emulator's limits give (measured by test_calibrate_against_emulator)."""


class Rig:
    """An emulator and a hardware env wired to it."""

    # A generous reply timeout by default: a busy machine must not turn a slow reply into a
    # timeout the test did not inject (tests of timeouts set their own).
    def __init__(self, faults: str = "", seed: int = 0, timeout_s: float = 1.0,
                 attempts: int = 3, policy: WindowPolicy | None = None) -> None:
        self.udp = UdpTransport("127.0.0.1", 0)
        self.emulator = FingerEmulator(EmulatorConfig(
            speed=SPEED, seed=seed, udp_target=self.udp.address, scans_per_datagram=10,
            faults=FaultSpec.parse(faults))).start()
        retry = RetryPolicy(timeout_s=timeout_s, max_attempts=attempts)
        port = SerialTransport(self.emulator.serial_path, timeout_s=timeout_s)
        self.controller = SerialMotionController(port, retry=retry)
        receiver = MemsUdpReceiver(self.udp, policy=policy)
        self.env = FingerHardwareEnv(self.controller, receiver, CALIBRATION,
                                     HardwareConfig(retry=retry, window_timeout_s=1.0), seed=seed)

    def motors_enabled(self) -> bool:
        return self.emulator.enabled(1) or self.emulator.enabled(2)

    def close(self) -> None:
        self.env.close()
        self.emulator.stop()


@pytest.fixture
def rig():
    rigs: list[Rig] = []

    def make(**kwargs) -> Rig:
        rigs.append(Rig(**kwargs))
        return rigs[-1]

    yield make
    for r in rigs:
        r.close()


def test_same_keys_and_specs_as_the_simulated_finger(rig):
    env = rig().env
    sim = SimulatedFingerEnv(surface="paper", seed=0)
    observation = env.observation_spec.clone()
    assert observation["window_valid"].dtype == torch.bool  # the one key the real finger adds
    del observation["window_valid"]
    assert observation == sim.observation_spec
    assert env.action_spec == sim.action_spec
    assert env.reward_spec == sim.reward_spec and env.done_spec == sim.done_spec


def test_rollout_end_to_end_and_di_on_close(rig):
    r = rig()
    check_env_specs(r.env, seed=0)
    torch.manual_seed(0)
    td = r.env.rollout(6, break_when_any_done=False)
    assert td["next", "mems"].shape == (6, 16, 125)
    assert td["next", "encoders"].shape == (6, 2) and td["next", "state"].shape == (6,)
    assert ((td["next", "encoders"] >= 0) & (td["next", "encoders"] <= 1)).all()
    assert td["next", "mems"].std(-1).gt(0).all()  # a live signal on every channel
    assert r.motors_enabled()
    metrics = r.env.hardware_metrics
    assert metrics["mems_windows"] >= 7 and metrics["timeouts"] == 0
    r.env.close()
    assert not r.motors_enabled()


def test_flex_moves_the_mcp_up_and_extend_moves_it_down(rig):
    # Each move is compared with the position the finger had just before it (the episode
    # starts are random, MCP in [0.1, 0.9] of its span, so there is room either way).
    env = rig().env
    for action, sign in ((2, 1.0), (5, -1.0)):  # flex, extend
        td = env.reset()
        before = td["encoders"][0]
        after = env.step(td.set("action", torch.tensor(action)))["next", "encoders"][0]
        assert sign * (after - before) > 0.02, (action, float(before), float(after))


@pytest.mark.parametrize("interrupt", [RuntimeError, KeyboardInterrupt])
def test_di_on_an_exception_and_on_ctrl_c(rig, monkeypatch, interrupt: type):
    r = rig()
    r.env.reset()
    assert r.motors_enabled()

    def fail(*args, **kwargs):
        raise interrupt("boom")

    monkeypatch.setattr(r.env.receiver, "window", fail)
    with pytest.raises(interrupt):
        r.env.step(r.env.reset().set("action", torch.tensor(0)))
    assert not r.motors_enabled()
    assert r.env.hardware_metrics[f"fault_{interrupt.__name__}"] == 1
    monkeypatch.undo()
    with pytest.raises(RuntimeError, match="after a fault"):  # no step with disabled motors
        r.env.step(TensorDict({"action": torch.tensor(0)}, batch_size=()))
    assert not r.motors_enabled()
    r.env.reset()  # a reset opens a new session
    assert r.motors_enabled()


def run_steps(r: Rig, n: int) -> None:
    td = r.env.reset()
    for k in range(n):
        td = r.env.step(td.set("action", torch.tensor(k % 8)))["next"]


def test_recoverable_datagram_faults_are_detected_and_counted(rig):
    # A tolerant window rule: this test is about detection and counting, not the rule.
    r = rig(faults="drop=0.04,duplicate=0.04,reorder=0.04,corrupt=0.02,truncate=0.02", seed=1,
            policy=WindowPolicy(max_missing_fraction=0.6, max_gap_samples=100))
    run_steps(r, 8)
    r.emulator.drain()  # the stream ends with a clean datagram: every fault can be seen
    r.env.receiver.poll(0.3)
    injected, metrics = r.emulator.injected.counts, r.env.hardware_metrics
    assert sum(injected[k] for k in ("drop", "duplicate", "reorder")) > 0
    assert metrics["mems_duplicated"] == injected["duplicate"]
    assert metrics["mems_reordered"] == injected["reorder"]
    assert metrics["mems_truncated"] == injected["truncate"]
    assert metrics["mems_corrupted"] == injected["corrupt"]
    assert metrics["mems_dropped"] == injected["drop"] + injected["truncate"] + injected["corrupt"]
    assert metrics["mems_windows_invalid"] == 0 and metrics["mems_windows_repaired"] >= 1


def test_a_single_lost_datagram_is_repaired_and_the_episode_continues(rig, monkeypatch):
    r = rig()
    env = r.env
    td = env.reset()
    receiver = env.receiver
    handle, next_slot = receiver.handle, receiver.next_slot
    window_start: list[int] = []
    lost: list[int] = []

    def remember_start(timeout_s: float) -> int:
        window_start.append(next_slot(timeout_s))
        return window_start[-1]

    def lose_one(data: bytes):  # lose exactly one datagram inside the step's window
        slot = receiver.slot_of(decode_datagram(data).timestamp_us)
        if window_start and not lost and slot >= window_start[0] + 20:
            lost.append(slot)
            return None
        return handle(data)

    monkeypatch.setattr(receiver, "next_slot", remember_start)
    monkeypatch.setattr(env.receiver, "handle", lose_one)
    td = env.step(td.set("action", torch.tensor(6)))["next"]
    metrics = env.hardware_metrics
    assert metrics["mems_windows_repaired"] == 1 and env.last_window_repaired_samples == 160
    env.step(td.set("action", torch.tensor(7)))  # the episode goes on


def test_lost_windows_are_marked_and_a_failing_link_stops_cleanly(rig):
    r = rig(faults="drop=0.6", policy=WindowPolicy(recent_windows=6, max_invalid_windows=3))
    env = r.env
    td = env.reset()
    valid = [bool(td["window_valid"])]
    with pytest.raises(MemsLinkError, match=r"4 of the last [4-6] windows invalid"):
        for k in range(10):
            td = env.step(td.set("action", torch.tensor(k % 8)))["next"]
            valid.append(bool(td["window_valid"]))
            assert td["mems"].isnan().any() != valid[-1]  # a lost window: NaN, never filled
            assert 0 <= int(td["state"]) < 36  # the primitive ran: its state is real
    assert valid.count(False) == 3  # the 4th invalid window stopped the run
    assert not r.motors_enabled()
    metrics = env.hardware_metrics
    assert metrics["fault_MemsLinkError"] == 1 and metrics["mems_windows_invalid"] == 4


def test_both_links_down_is_named_as_both(rig):
    r = rig(timeout_s=0.1, attempts=1)
    td = r.env.reset()
    r.emulator.stop()  # the emulator (or the finger's supply) goes away
    with pytest.raises(LinksDownError, match=r"both links failed.*(MEMS|controllers).*then"):
        r.env.step(td.set("action", torch.tensor(0)))
    assert r.env.disable_failures  # DI could not be confirmed, and the env says so


@pytest.mark.parametrize("kind", ["timeout", "garbage"])
def test_recoverable_serial_faults_are_retried_and_counted(rig, kind: str):
    # 0.5 s: a busy machine must not turn a slow real reply into an extra "timeout".
    r = rig(faults=f"{kind}=0.05", seed=2, timeout_s=0.5, attempts=4)
    run_steps(r, 5)
    seen = r.env.hardware_metrics["timeouts" if kind == "timeout" else "garbage"]
    assert seen == r.emulator.injected.counts[kind] > 0


def test_overtemperature_stops_cleanly(rig):
    r = rig(faults="overtemp=0.02", seed=3)
    with pytest.raises(OvertemperatureError):
        run_steps(r, 40)
    assert not r.motors_enabled()
    assert r.env.hardware_metrics["fault_OvertemperatureError"] == 1
    assert r.env.hardware_metrics["error_overtemperature"] >= 1


def test_lost_port_stops_cleanly(rig):
    r = rig(faults="lose_port=40")
    with pytest.raises(PortLostError):
        run_steps(r, 20)
    assert r.env.hardware_metrics["fault_PortLostError"] == 1
    assert r.emulator.injected.counts["lose_port"] == 1
    assert "PortLostError" in (r.env.last_fault or "")


def test_calibrate_against_the_emulator():
    udp = UdpTransport("127.0.0.1", 0)
    with FingerEmulator(EmulatorConfig(speed=SPEED, udp_target=udp.address)) as emu:
        controller = SerialMotionController(SerialTransport(emu.serial_path, timeout_s=0.2))
        calibration = calibrate_encoders(controller, CalibrationSettings(settle_s=0.1, poll_s=0.02))
        controller.close()
        assert not emu.enabled(1) and not emu.enabled(2)
    udp.close()
    mcp_offset, pdip_offset = emu.config.mcp_counts[0], emu.config.pdip_counts[0]
    assert abs(calibration.mcp_counts_at_0 - mcp_offset) < 500
    assert calibration.mcp_counts_at_1 > calibration.mcp_counts_at_0 + 5000
    assert calibration.pdip_counts_at_1 > calibration.pdip_counts_at_0 + 1000
    assert abs(calibration.pdip_counts_at_0 - pdip_offset) < 1000


def test_calibration_file_round_trip_and_errors(tmp_path: Path):
    path = tmp_path / "calibration.json"
    CALIBRATION.save(path)
    assert EncoderCalibration.load(path) == CALIBRATION
    assert CALIBRATION.normalise(1, 7000) == pytest.approx(0.5)
    assert CALIBRATION.normalise(1, 0) == 0.0 and CALIBRATION.counts(2, 1.0) == 6000
    with pytest.raises(FileNotFoundError, match="tactile-rl calibrate"):
        EncoderCalibration.load(tmp_path / "missing.json")
    path.write_text(json.dumps({"mcp_counts_at_0": 1}))
    with pytest.raises(ValueError, match="integer fields"):
        EncoderCalibration.load(path)
    with pytest.raises(ValueError, match="did not move"):
        EncoderCalibration(5, 5, 0, 1)


@pytest.mark.parametrize(("spec", "words"), [("drop", "needs a value"), ("fog=0.1", "unknown"),
                                             ("drop=2", "in \\[0, 1\\]"), ("drop=x", "number"),
                                             ("lose_port=0", ">= 1"),
                                             ("drop=0.1,drop=0.2", "twice")])
def test_fault_spec_errors(spec: str, words: str):
    with pytest.raises(ValueError, match=words):
        FaultSpec.parse(spec)


@pytest.mark.slow
def test_emulate_and_calibrate_commands(tmp_path: Path, free_udp_port: int, tactile_rl_here):
    udp = f"127.0.0.1:{free_udp_port}"
    link = tmp_path / "finger"
    # Ctrl-C as in a terminal, even where this test runs with SIGINT ignored (a shell's
    # background job; Python keeps an inherited SIG_IGN): with a handler here, the child
    # starts with SIGINT at its default.
    ignored = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        emulate = subprocess.Popen(
            [sys.executable, "-m", "tactile_rl.trainers.emulate", "--surface", "paper",
             "--serial-link", str(link), "--udp", udp, "--speed", "20", "--duration-s", "900"],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, ignored)
    try:
        assert emulate.stdout is not None
        assert "emulated finger on" in emulate.stdout.readline()
        out = tmp_path / "cal.json"
        command = [sys.executable, "-m", "tactile_rl.trainers.calibrate", "--serial", str(link),
                   "--output", str(out), "--settle-s", "0.1", "--udp", udp]
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert EncoderCalibration.load(out).mcp_counts_at_1 > 5000
        assert "MEMS stream: " in done.stdout and "CHIDs 0x08..0x17" in done.stdout
        by_position = subprocess.run([*command, "--force", "--chid-map", "0..15"], cwd=ROOT,
                                     capture_output=True, text=True, timeout=300)
        assert by_position.returncode == 1
        assert ("every datagram carries CHIDs 0x08..0x17; expected 0x00..0x0F: is the board "
                "wired single-ended? see --chid-map") in by_position.stderr
    finally:
        emulate.send_signal(signal.SIGINT)  # Ctrl-C: it stops cleanly and reports
        try:
            rest, _ = emulate.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            emulate.kill()  # leave no emulator running behind a failed test
            emulate.communicate()
            raise
    assert emulate.returncode == 0 and "injected faults" in rest
    # The two refusals in this process, through the tactile-rl command.
    missing = tactile_rl_here("calibrate", "--serial", str(tmp_path / "nothing"), "--output",
                              str(tmp_path / "c.json"))
    assert missing.returncode == 1 and "cannot open serial port" in missing.stderr
    bad = tactile_rl_here("emulate", "--surface", "paper", "--faults", "fog=1", "--duration-s",
                          "0.1")
    assert bad.returncode != 0 and "unknown fault 'fog'" in bad.stderr


def test_three_episodes_end_with_the_motors_disabled(rig):
    r = rig(seed=4)
    policy_generator = torch.Generator().manual_seed(4)
    for _ in range(3):
        td = r.env.reset()
        assert td["mems"].shape == (16, 125) and td["state"].shape == ()
        for _ in range(4):
            action = torch.randint(8, (), generator=policy_generator)
            td = r.env.step(td.set("action", action))["next"]
            assert td["encoders"].shape == (2,) and 0 <= int(td["state"]) < 36
    r.env.close()
    assert not r.motors_enabled()
    assert r.env.hardware_metrics["mems_windows"] == 15
