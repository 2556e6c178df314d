"""Hardware-env overhead (issue 8): wall time per step beyond the 0.329 s primitive, against
the emulator at 1x real time over a pty and loopback UDP.

A step's window is the 125 samples after the last one received before its move command, so
its nominal wall time is 125 / 380 Hz = 0.329 s minus the time since that sample arrived; the
overhead quoted is the mean step time minus 0.329 s (the serial commands, the POS reads, the
hold commands and the window assembly), and the time spent outside waiting for samples.

Run: ``python benchmarks/hardware.py [steps]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import torch

from envs.hardware.calibration import EncoderCalibration
from envs.hardware.emulator import EmulatorConfig, FingerEmulator
from envs.hardware.env import FingerHardwareEnv, HardwareConfig
from envs.hardware.mems_udp import SAMPLE_RATE_HZ, MemsUdpReceiver
from envs.hardware.motion import SerialMotionController
from envs.hardware.transport import SerialTransport, UdpTransport


def main(steps: int = 30) -> None:
    udp = UdpTransport("127.0.0.1", 0)
    emulator = FingerEmulator(EmulatorConfig(speed=1.0, udp_target=udp.address)).start()
    controller = SerialMotionController(SerialTransport(emulator.serial_path))
    env = FingerHardwareEnv(controller, MemsUdpReceiver(udp),
                            EncoderCalibration(1000, 13000, -100, 6000), HardwareConfig(), seed=0)
    nominal_s = 125 / SAMPLE_RATE_HZ
    try:
        td = env.reset()
        times, waits = [], []
        original = env.receiver.wait_for_slot

        def timed_wait(slot: int, timeout_s: float) -> bool:
            start = time.perf_counter()
            try:
                return original(slot, timeout_s)
            finally:
                waits.append(time.perf_counter() - start)

        env.receiver.wait_for_slot = timed_wait  # type: ignore[method-assign]
        for k in range(steps):
            start = time.perf_counter()
            td = env.step(td.set("action", torch.tensor(k % 8)))["next"]
            times.append(time.perf_counter() - start)
    finally:
        env.close()
        emulator.stop()
    mean_s = statistics.fmean(times)
    busy_ms = [1e3 * (t - w) for t, w in zip(times, waits, strict=True)]
    print(f"FingerHardwareEnv vs emulator at 1x, {steps} steps: mean step {1e3 * mean_s:.1f} ms, "
          f"overhead vs {1e3 * nominal_s:.1f} ms: {1e3 * (mean_s - nominal_s):+.1f} ms; "
          f"time not waiting for samples: median {statistics.median(busy_ms):.1f} ms, "
          f"max {max(busy_ms):.1f} ms (target: overhead <= 5 ms)")
    print("metrics:", env.hardware_metrics)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30)
