"""Hardware-env overhead (issue 8): wall time per step beyond the 0.329 s primitive, against
the emulator at 1x real time over a pty and loopback UDP.

A step's window is the 125 samples after the last one received before its move command, so
its nominal wall time is 125 / 380 Hz = 0.329 s minus the time since that sample arrived; the
overhead quoted is the mean step time minus 0.329 s (the serial commands, the POS reads, the
hold commands and the window assembly), and the time spent outside waiting for samples.

``--world`` times the exploration's path instead:
:class:`~tactile_rl.envs.hardware_world.HardwareFingerWorld` steps (the env's step plus the
spectrum of the window), as ``explore --env finger-hw`` runs them.

By default the emulator is its own ``tactile-rl emulate`` process, as a user runs it;
``--in-process`` makes it a thread of the benchmark's process (then it competes with the env
for the GIL, which this measures too).

``--faults SPEC`` gives the emulator a fault spec (e.g. ``drop=0.05,duplicate=0.01,reorder=0.01``,
the lossy link of issue 15); the benchmark then also reports the lost windows.

Run: ``python benchmarks/hardware.py [steps] [--world] [--in-process] [--faults SPEC]
[--json PATH | --no-json]`` (the figures also go to ``benchmarks/results/hardware.json``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from record import BenchmarkRecord, add_json_options

from tactile_rl.envs.finger.simulation import FingerConfig
from tactile_rl.envs.finger_observer import POSITIONING_KEY
from tactile_rl.envs.finger_world import FingerWorldConfig
from tactile_rl.envs.hardware.calibration import EncoderCalibration
from tactile_rl.envs.hardware.emulator import EmulatorConfig, FingerEmulator
from tactile_rl.envs.hardware.env import FingerHardwareEnv, HardwareConfig
from tactile_rl.envs.hardware.faults import FaultSpec
from tactile_rl.envs.hardware.mems_udp import SAMPLE_RATE_HZ, MemsUdpReceiver
from tactile_rl.envs.hardware.motion import SerialMotionController
from tactile_rl.envs.hardware.transport import SerialTransport, UdpTransport
from tactile_rl.envs.hardware_world import HardwareFingerWorld

SURFACE = "coarse_textile"


@contextlib.contextmanager
def emulator_link(udp_address: tuple[str, int], in_process: bool,
                  faults: str = "") -> Iterator[str]:
    """The emulator at 1x sending to ``udp_address``; yields its serial path.

    By default it is a separate ``tactile-rl emulate`` process, as a user runs it (and as the
    real finger is: nothing of it shares the env's interpreter); ``in_process`` runs it as a
    thread of this process instead, which then competes with the env for the GIL.
    """
    if in_process:
        emulator = FingerEmulator(EmulatorConfig(finger=FingerConfig(surface=SURFACE),
                                                 speed=1.0, udp_target=udp_address,
                                                 faults=FaultSpec.parse(faults))).start()
        try:
            yield emulator.serial_path
        finally:
            emulator.stop()
        return
    with tempfile.TemporaryDirectory() as folder:
        link = Path(folder) / "finger"
        process = subprocess.Popen(
            [sys.executable, "-m", "tactile_rl.trainers.cli", "emulate", "--surface", SURFACE,
             "--serial-link", str(link), "--udp", f"{udp_address[0]}:{udp_address[1]}",
             "--faults", faults],
            stdout=subprocess.DEVNULL, env={**os.environ, "OMP_NUM_THREADS": "1"})
        try:
            deadline = time.monotonic() + 120
            while not link.exists():
                if process.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("the emulator process did not start")
                time.sleep(0.1)
            yield str(link)
        finally:
            process.terminate()
            process.wait(timeout=30)


def main(record: BenchmarkRecord, steps: int = 30, world: bool = False, in_process: bool = False,
         faults: str = "") -> None:
    # as explore runs the finger: threads only contend (docs/design.md#threads)
    torch.set_num_threads(1)
    udp = UdpTransport("127.0.0.1", 0)
    with emulator_link(udp.address, in_process, faults) as serial_path:
        measure(udp, serial_path, steps, world, in_process, record)
    record.write()


def measure(udp: UdpTransport, serial_path: str, steps: int, world: bool,
            in_process: bool, record: BenchmarkRecord) -> None:
    controller = SerialMotionController(SerialTransport(serial_path))
    env = FingerHardwareEnv(controller, MemsUdpReceiver(udp),
                            EncoderCalibration(1000, 13000, -100, 6000), HardwareConfig(), seed=0,
                            positioning_key=POSITIONING_KEY)
    nominal_s = 125 / SAMPLE_RATE_HZ
    try:
        adapter = (HardwareFingerWorld(env, FingerWorldConfig(surface=SURFACE,
                                                              calibration_repetitions=2))
                   if world else None)
        if adapter is not None:
            adapter.reset(np.array([0]))
        else:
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
            if adapter is not None:
                adapter.step(np.array([k % 8]))
            else:
                td = env.step(td.set("action", torch.tensor(k % 8)))["next"]
            times.append(time.perf_counter() - start)
    finally:
        env.close()
    mean_s = statistics.fmean(times)
    busy_ms = [1e3 * (t - w) for t, w in zip(times, waits, strict=True)]
    what = "HardwareFingerWorld (env + spectrum)" if world else "FingerHardwareEnv"
    where = "in this process" if in_process else "in its own process"
    print(f"{what} vs emulator ({where}) at 1x, {steps} steps: mean step {1e3 * mean_s:.1f} ms, "
          f"overhead vs {1e3 * nominal_s:.1f} ms: {1e3 * (mean_s - nominal_s):+.1f} ms mean, "
          f"{1e3 * (statistics.median(times) - nominal_s):+.1f} ms median; "
          f"time not waiting for samples: median {statistics.median(busy_ms):.1f} ms, "
          f"max {max(busy_ms):.1f} ms (target: overhead <= 5 ms)")
    record.add("mean step", 1e3 * mean_s, "ms")
    record.add("overhead over the nominal step, mean", 1e3 * (mean_s - nominal_s), "ms",
               ("<=", 5))
    record.add("overhead over the nominal step, median",
               1e3 * (statistics.median(times) - nominal_s), "ms")
    record.add("time not waiting for samples, median", statistics.median(busy_ms), "ms")
    record.add("time not waiting for samples, max", max(busy_ms), "ms")
    metrics = env.hardware_metrics
    print(f"lost windows: {metrics['mems_windows_invalid']} of {metrics['mems_windows']}; "
          f"metrics:", {k: v for k, v in metrics.items() if v})
    record.add("lost windows", int(metrics["mems_windows_invalid"]), "windows",
               note=f"of {metrics['mems_windows']}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("steps", type=int, nargs="?", default=30)
    parser.add_argument("--world", action="store_true",
                        help="time HardwareFingerWorld.step (the explore path)")
    parser.add_argument("--in-process", action="store_true",
                        help="run the emulator as a thread of this process (it then competes "
                             "with the env for the GIL)")
    parser.add_argument("--faults", default="", metavar="SPEC",
                        help="the emulator's fault spec, e.g. drop=0.05,duplicate=0.01")
    add_json_options(parser)
    options = parser.parse_args()
    main(BenchmarkRecord("hardware", options), options.steps, options.world, options.in_process,
         options.faults)
