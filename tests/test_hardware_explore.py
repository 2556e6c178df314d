"""Curious exploration on the real finger's stack (``explore --env finger-hw``) against the
emulator: the world, three episodes end to end, each fault kind through the command line
(recoverable: counted and the episode goes on; unrecoverable: DI, checkpoint, a message with
the resume command, and the resume), and the option errors.

Faults are scheduled at serial command numbers (``kind@N``): a run's command count is fixed
(14 to open the session: ANSW2 and POS per node, then the limits, V, EN and POS; then 10 per
reset or primitive: 224 in episode 1, 210 in each one after), so ``N = 300`` falls in episode
2 whatever the machine's load.
"""

from __future__ import annotations

import argparse
import csv
import shlex
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from tactile_rl.agent import AgentConfig
from tactile_rl.envs.finger.simulation import FingerConfig
from tactile_rl.envs.finger_world import FingerWorld, FingerWorldConfig
from tactile_rl.envs.hardware.calibration import EncoderCalibration
from tactile_rl.envs.hardware.emulator import EmulatorConfig, FingerEmulator
from tactile_rl.envs.hardware.faults import FaultSpec
from tactile_rl.envs.hardware_world import HardwareFingerWorld, HardwareLink
from tactile_rl.trainers import cli as tactile_rl
from tactile_rl.trainers.checkpoint import load_checkpoint, save_checkpoint
from tactile_rl.trainers.explore import run
from tactile_rl.trainers.options.explore import add_arguments
from tactile_rl.trainers.run import read_metrics
from tactile_rl.trainers.run_config import RunConfig

ROOT = Path(__file__).resolve().parents[1]
SURFACE = "coarse_textile"
SPEED = 20.0
"""The emulator's speed (x real time): a 20-step episode takes ~0.4 s."""
CALIBRATION = EncoderCalibration(1000, 13000, -100, 6000)
"""Close to what the emulator's limits give (test_hardware_env measures it)."""
EPISODE_2_STEP_1 = 14 + 210 + 10 + 1
"""The first command of episode 2's first primitive (its first ``LA``)."""
IN_EPISODE_2 = 300


class Bench:
    """A serial link path and a UDP port that successive emulators serve (as a replugged
    finger would: the resume command stays valid)."""

    def __init__(self, tmp_path: Path, port: int) -> None:
        self.tmp_path = tmp_path
        self.link = tmp_path / "finger"
        self.port = port
        self.calibration = tmp_path / "calibration.json"
        CALIBRATION.save(self.calibration)
        self.run_dir = tmp_path / "run"
        self.emulator: FingerEmulator | None = None

    def start(self, faults: str = "", seed: int = 0) -> FingerEmulator:
        self.stop()
        config = EmulatorConfig(finger=FingerConfig(surface=SURFACE), speed=SPEED, seed=seed,
                                udp_target=("127.0.0.1", self.port), scans_per_datagram=10,
                                faults=FaultSpec.parse(faults))
        self.emulator = FingerEmulator(config, serial_link=str(self.link)).start()
        return self.emulator

    def stop(self) -> None:
        if self.emulator is not None:
            self.emulator.stop()
            self.emulator = None

    def motors_enabled(self) -> bool:
        assert self.emulator is not None
        return self.emulator.enabled(1) or self.emulator.enabled(2)

    def args(self, *extra: str, episodes: int = 3, calibration: bool = True) -> list[str]:
        """``explore`` options; 1 s reply timeouts so load cannot fake a timeout."""
        words = ["--env", "finger-hw", "--serial", str(self.link), "--udp",
                 f"127.0.0.1:{self.port}", "--episodes", str(episodes),
                 "--calibration-repetitions", "2", "--reply-timeout-s", "1.0",
                 "--run-dir", str(self.run_dir), "--quiet"]
        if calibration:
            words += ["--calibration", str(self.calibration)]
        return [*words, *extra]


@pytest.fixture
def bench(tmp_path: Path, free_udp_port: int) -> Iterator[Bench]:
    made = Bench(tmp_path, free_udp_port)
    yield made
    made.stop()


def explore_cli(argv: list[str]) -> int:
    """``tactile-rl explore ARGV`` in this process (the emulator's thread serves it)."""
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return run(parser.parse_args(argv))


def rows_of(bench: Bench) -> list[dict[str, str]]:
    return read_metrics(bench.run_dir / "metrics.csv")


def column(rows: list[dict[str, str]], name: str) -> list[int]:
    return [int(r[name]) for r in rows]


def test_the_hardware_world_observes_like_the_simulated_world(bench: Bench, tmp_path: Path):
    bench.start()
    config = FingerWorldConfig(surface=SURFACE, calibration_repetitions=2)
    link = HardwareLink(serial=str(bench.link), udp=f"127.0.0.1:{bench.port}",
                        reply_timeout_s=1.0)
    world = HardwareFingerWorld.connect(link, CALIBRATION, config, seed=1)
    try:
        simulated = FingerWorld(config, seed=1)
        assert world.channels == simulated.channels and len(world.channels) == 3
        assert world.num_features == simulated.num_features == 189
        assert (world.n_states, world.n_primitives) == (36, 8)
        first = world.reset(np.array([0]))
        assert world.finger_env.last_positioning is not None
        assert world.finger_env.last_positioning.shape == (16, 250)
        spectrum = first.observation["spectrum"]
        assert spectrum.shape == (1, 189) and spectrum.dtype == torch.float32
        assert 0 <= first.state[0] < 36
        for action in range(8):
            step = world.step(np.array([action]))
            assert step.observation["spectrum"].shape == (1, 189) and 0 <= step.state[0] < 36
            assert torch.isfinite(step.observation["spectrum"]).all()
        save_checkpoint(tmp_path / "w.pt", {"world": world.state_dict()})  # weights_only-safe
        state = load_checkpoint(tmp_path / "w.pt")["world"]
        assert state["calibration"]["mcp_counts_at_1"] == 13000
        draws = torch.rand(2, generator=world.finger_env.generator)
        world.load_state_dict(state)  # the start-position generator goes back
        assert torch.equal(torch.rand(2, generator=world.finger_env.generator), draws)
        assert bench.motors_enabled()
    finally:
        world.close()
    assert not bench.motors_enabled()


def test_three_curious_episodes_end_to_end(bench: Bench, capsys):
    bench.start()
    assert explore_cli(bench.args(calibration=False)) == 0  # calibration measured first
    out = capsys.readouterr().out
    assert "3 episodes" in out and "hardware counters" in out
    assert not bench.motors_enabled()
    run_dir = bench.run_dir
    measured = EncoderCalibration.load(run_dir / "calibration.json")
    assert abs(measured.mcp_counts_at_0 - 1000) < 500
    rows = rows_of(bench)
    assert [int(r["episode"]) for r in rows] == [1, 2, 3]
    assert column(rows, "commands") == [224, 210, 210]  # session + 21 moves, then 21 moves
    assert column(rows, "mems_windows") == [21, 21, 21]  # reset + tau_e = 20 primitives
    for name in ("timeouts", "garbage", "retries", "mems_windows_invalid", "mems_corrupted"):
        assert column(rows, name) == [0, 0, 0], name
    assert all(sum(map(int, r["cluster_counts"].split(";"))) == 20 for r in rows)
    last = load_checkpoint(run_dir / "last.pt")
    assert last["episode"] == 3 and (run_dir / "checkpoint-3.pt").exists()
    config = RunConfig.from_dict(last["config"])
    assert config.env == "finger-hw" and config.agent == AgentConfig.finger()
    assert config.abstractor_kind == "kmeans"
    assert last["agent"]["abstractor.means"].shape == (5, 189)  # k-means on 3 x 63 bins
    log = (run_dir / "hardware.log").read_text()
    assert "episode 3: commands=210" in log and "session closed" in log


@pytest.mark.parametrize("kind", [  # one kind in make test-fast
    "timeout", pytest.param("duplicate", marks=pytest.mark.slow),
    pytest.param("drop", marks=pytest.mark.slow)])
def test_recoverable_faults_are_counted_and_the_episode_goes_on(bench: Bench, kind: str):
    emulator = bench.start(f"{kind}@{EPISODE_2_STEP_1}")
    assert explore_cli(bench.args(episodes=2)) == 0
    assert emulator.injected.counts[kind] == 1
    rows = rows_of(bench)
    assert len(rows) == 2 and column(rows, "mems_windows") == [21, 21]
    if kind == "timeout":  # one reply lost, the command sent again
        assert column(rows, "timeouts") == [0, 1] and column(rows, "retries") == [0, 1]
    elif kind == "duplicate":
        assert column(rows, "mems_duplicated") == [0, 1]
    else:  # 10 scans x 16 channels interpolated in the step's window
        assert column(rows, "mems_windows_repaired") == [0, 1]
        assert column(rows, "mems_samples_repaired") == [0, 160]
        assert int(rows[1]["mems_dropped"]) >= 1  # (the kernel may drop more between reads)
    assert not (bench.run_dir / "hardware-faults.csv").exists()
    assert "episode 2:" in (bench.run_dir / "hardware.log").read_text()
    assert not bench.motors_enabled()


@pytest.mark.slow
def test_a_lost_window_is_counted_and_the_run_goes_on(bench: Bench):
    # Three datagrams in a row (30 samples) lost in episode 2's first primitive: more than
    # the repair rule's 25-sample gap, so that window is lost, and the episode goes on.
    spec = ",".join(f"drop@{EPISODE_2_STEP_1 + k}" for k in range(3))
    emulator = bench.start(spec)
    assert explore_cli(bench.args(episodes=2)) == 0
    assert emulator.injected.counts["drop"] == 3
    rows = rows_of(bench)
    assert column(rows, "windows_lost") == [0, 1] == column(rows, "mems_windows_invalid")
    assert column(rows, "mems_windows") == [21, 21]
    # The lost step gives no cluster: 19 of episode 2's 20 steps are classified.
    assert [sum(map(int, r["cluster_counts"].split(";"))) for r in rows] == [20, 19]
    assert not (bench.run_dir / "hardware-faults.csv").exists()
    assert not bench.motors_enabled()


UNRECOVERABLE = {
    "port loss": ("lose_port=300", "PortLostError"),
    "overtemperature": (f"overtemp@{IN_EPISODE_2}", "OvertemperatureError"),
    "repeated error": (",".join(f"timeout@{IN_EPISODE_2 + k}" for k in range(3)),
                       "MotionTimeoutError"),
    "sensor stopped": (f"sensor_stop@{IN_EPISODE_2}", "MemsLinkError"),
}


@pytest.mark.parametrize("fault", [  # one kind in make test-fast
    fault if fault == "overtemperature" else pytest.param(fault, marks=pytest.mark.slow)
    for fault in UNRECOVERABLE])
def test_an_unrecoverable_fault_stops_cleanly_and_the_run_resumes(bench: Bench, capsys,
                                                                   fault: str):
    spec, error_name = UNRECOVERABLE[fault]
    bench.start(spec)
    assert explore_cli(bench.args()) == 1
    message = capsys.readouterr().err
    assert f"hardware fault in episode 2: {error_name}" in message
    assert "checkpointed at episode 1" in message
    if fault == "port loss":  # DI cannot travel over a lost port: the message says so
        assert "DI could NOT be confirmed" in message and "switch off" in message
    else:
        assert "Both motors were disabled (DI)." in message
        assert not bench.motors_enabled()
    assert load_checkpoint(bench.run_dir / "last.pt")["episode"] == 1
    assert len(rows_of(bench)) == 1
    with (bench.run_dir / "hardware-faults.csv").open() as handle:
        (stopped,) = list(csv.DictReader(handle))
    assert stopped["episode"] == "2" and stopped["fault"].startswith(error_name)
    assert stopped["checkpoint_episode"] == "1"
    if fault == "repeated error":
        assert (stopped["timeouts"], stopped["retries"]) == ("3", "2")
    if fault == "overtemperature":
        assert stopped["error_overtemperature"] == "1"
    first_row = rows_of(bench)[0]

    command = next(line.strip() for line in message.splitlines()
                   if line.startswith("  tactile-rl explore "))
    words = shlex.split(command)
    assert words[:2] == ["tactile-rl", "explore"] and words[-1] == "--resume"
    bench.start()  # the cause fixed: a cool, connected finger
    assert explore_cli(words[2:]) == 0
    rows = rows_of(bench)
    assert [int(r["episode"]) for r in rows] == [1, 2, 3] and rows[0] == first_row
    assert column(rows, "commands")[1:] == [224, 210]  # a new session opens on resume
    assert load_checkpoint(bench.run_dir / "last.pt")["episode"] == 3
    assert not bench.motors_enabled()


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_with_the_resume_command(bench: Bench, capsys, monkeypatch):
    bench.start()
    step = HardwareFingerWorld.step
    calls: list[int] = []

    def interrupted_step(self: HardwareFingerWorld, action: int):
        calls.append(action)
        if len(calls) == 25:  # in episode 2, between two primitives
            raise KeyboardInterrupt
        return step(self, action)

    monkeypatch.setattr(HardwareFingerWorld, "step", interrupted_step)
    assert explore_cli(bench.args()) == 130
    message = capsys.readouterr().err
    assert "interrupted (Ctrl-C) in episode 2" in message and "--resume" in message
    assert "Both motors were disabled (DI)." in message and not bench.motors_enabled()
    assert load_checkpoint(bench.run_dir / "last.pt")["episode"] == 1


@pytest.mark.slow
def test_the_process_exits_non_zero_with_the_message_and_no_traceback(bench: Bench):
    bench.start(f"overtemp@{IN_EPISODE_2}")
    done = subprocess.run([sys.executable, "-m", "tactile_rl.trainers.cli", "explore",
                           *bench.args()],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert "OvertemperatureError" in done.stderr and "Let the motors cool down" in done.stderr
    assert f"--run-dir {bench.run_dir} --resume" in done.stderr
    assert not bench.motors_enabled()



@pytest.mark.parametrize(("argv", "words"), [
    (["--env", "finger-hw"], "needs --serial PATH"),
    (["--env", "finger-hw", "--serial", "x", "--udp", "localhost"], "HOST:PORT"),
    (["--env", "finger-hw", "--serial", "x", "--mcp-step-rad", "0.2"],
     "simulated-finger fields"),
    (["--env", "finger-sim", "--serial", "/dev/ttyUSB0"], "--serial: real-finger options"),
    (["--env", "finger-hw", "--serial", "x", "--reply-timeout-s", "0"], "timeout_s must be"),
    (["--env", "finger-hw", "--serial", "x", "--chid-map", "0..7"], "--chid-map '0..7' gives 8"),
])
def test_bad_finger_hw_options_are_named(capsys, argv: list[str], words: str):
    assert tactile_rl.main(["explore", *argv]) == 2
    assert words in capsys.readouterr().err


def test_a_missing_port_or_calibration_is_named(tmp_path: Path, capsys):
    base = ["explore", "--env", "finger-hw", "--serial", str(tmp_path / "no-such-port"),
            "--run-dir", str(tmp_path / "run"), "--quiet"]
    assert tactile_rl.main([*base, "--calibration", str(tmp_path / "missing.json")]) == 2
    assert "tactile-rl calibrate" in capsys.readouterr().err
    CALIBRATION.save(tmp_path / "cal.json")
    assert tactile_rl.main([*base, "--calibration", str(tmp_path / "cal.json")]) == 1
    err = capsys.readouterr().err
    assert "before the first episode: PortLostError: cannot open serial port" in err


@pytest.mark.parametrize(("spec", "expected"), [
    ("overtemp@300", (("overtemp", 300),)),
    ("timeout@5, timeout@6,drop=0.1", (("timeout", 5), ("timeout", 6))),
])
def test_scheduled_faults_parse(spec: str, expected: tuple[tuple[str, int], ...]):
    assert FaultSpec.parse(spec).scheduled == expected
    assert FaultSpec.parse(spec).scheduled_at(expected[0][1]) == [expected[0][0]]


@pytest.mark.parametrize(("spec", "words"), [("fog@3", "unknown scheduled fault"),
                                             ("drop@x", "command number"),
                                             ("drop@0", ">= 1"),
                                             ("drop@4,drop@4", "given twice")])
def test_scheduled_fault_errors(spec: str, words: str):
    with pytest.raises(ValueError, match=words):
        FaultSpec.parse(spec)
