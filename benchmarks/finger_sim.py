"""Real-time factor of the simulated finger with the MEMS sensor model included.

Runs random-primitive episodes (reset with its positioning phase, then 20 primitives) through
the plain :class:`~envs.finger.simulation.FingerSimulation` and through the TorchRL
``SimulatedFingerEnv``, and prints simulated seconds per wall-clock second. Every simulated
second includes the physics (MuJoCo at 1140 Hz) and the 16-channel MEMS synthesis at 4560 Hz
with anti-aliasing and decimation to 380 Hz.

    python benchmarks/finger_sim.py [--episodes 20] [--surface grating320]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from envs.finger.env import SimulatedFingerEnv
from envs.finger.simulation import STEPS_PER_SAMPLE, FingerConfig, FingerSimulation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--steps", type=int, default=20, help="primitives per episode")
    parser.add_argument("--surface", default="grating320")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = FingerConfig(surface=args.surface)
    rng = np.random.default_rng(0)
    actions = rng.integers(8, size=(args.episodes, args.steps))
    dt = config.geometry.timestep_s

    sim = FingerSimulation(config, seed=0)
    samples = 0
    start = time.perf_counter()
    for episode in range(args.episodes):
        samples += sim.reset()[2].shape[1] * 2  # the positioning phase records 2 windows
        for action in actions[episode]:
            samples += sim.step(int(action))[2].shape[1]
    wall = time.perf_counter() - start
    simulated = samples * STEPS_PER_SAMPLE * dt
    print(f"plain FingerSimulation: {simulated:.1f} s simulated in {wall:.2f} s wall: "
          f"{simulated / wall:.1f}x real time ({args.episodes} episodes x {args.steps} "
          f"primitives + resets, surface {args.surface})")

    env = SimulatedFingerEnv(config, seed=0)
    start = time.perf_counter()
    for episode in range(args.episodes):
        td = env.reset()
        for action in actions[episode]:
            td = env.step(td.set("action", torch.tensor(int(action))))["next"]
    wall = time.perf_counter() - start
    print(f"TorchRL SimulatedFingerEnv: {simulated:.1f} s simulated in {wall:.2f} s wall: "
          f"{simulated / wall:.1f}x real time")


if __name__ == "__main__":
    main()
