"""The simulated finger's cost per primitive: the physics alone, and through TorchRL.

Times one primitive (one MEMS window) on four paths, interleaved in rounds within one run
(medians of the per-round means, so the ratios compare like with like on a shared machine):

- ``physics``: the plain :class:`~tactile_rl.envs.finger.simulation.FingerSimulation` step
  (MuJoCo at 1140 Hz and the 16-channel MEMS synthesis at 4560 Hz, decimated to 380 Hz);
- ``env``: the same through the TorchRL ``SimulatedFingerEnv`` (``env.step``);
- ``physics + spectrum``: the plain step, then the streaming spectrum of its window by hand
  (``SpectrumTransform.spectrum``): the computation the agent needs, with no TorchRL at all;
- ``world``: what training runs, one primitive through
  ``TorchRLWorld(TransformedEnv(SimulatedFingerEnv, SpectrumTransform))``
  (:class:`tactile_rl.envs.finger_world.FingerWorld`).

The env overhead is ``world - (physics + spectrum)`` (TorchRL's tensordicts, the transform's
hooks, the world's conversions), as a share of ``physics`` (target <= 10%). Each path is
timed in wall time and in the process's CPU time: on a shared machine the CPU time is the
steadier measure of what a path costs (the other processes' share of the cores is not in
it), and the overhead is quoted from it. Real-time factors: simulated seconds (0.329 s a
primitive) per wall second. Run at torch's default threads (the
library's switch to one thread for small work, :mod:`tactile_rl.threads`, held off), then at
1 thread:

    python benchmarks/finger_sim.py [--steps 40] [--rounds 7] [--surface grating320]

The figures also go to ``benchmarks/results/finger_sim.json`` (``--json PATH``, ``--no-json``).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch
from record import BenchmarkRecord, add_json_options

from tactile_rl import threads as threads_module
from tactile_rl.envs.finger.env import SimulatedFingerEnv
from tactile_rl.envs.finger.simulation import STEPS_PER_SAMPLE, WINDOW_SAMPLES, FingerSimulation
from tactile_rl.envs.finger_world import FingerWorld, FingerWorldConfig, finger_config
from tactile_rl.transforms.spectrum import SpectrumTransform

PATHS = ("physics", "env", "physics + spectrum", "world")


def _paths(surface: str) -> dict[str, Callable[[int], object]]:
    """One primitive on each path (each path its own finger, seed 0)."""
    config = FingerWorldConfig(surface=surface, calibration_repetitions=2)
    world = FingerWorld(config, seed=0)
    world.reset(np.array([0]))
    sim = FingerSimulation(finger_config(config), seed=0)
    sim.reset()
    by_hand = FingerSimulation(finger_config(config), seed=0)
    by_hand.reset()
    spectrum = SpectrumTransform(world.spectrum_config)
    env = SimulatedFingerEnv(finger_config(config), seed=0)
    root = env.reset()

    def env_step(action: int) -> object:
        nonlocal root
        root = env.step(root.set("action", torch.tensor(action)))["next"]
        return root

    def world_step(action: int) -> object:
        return world.step(np.array([action]))

    def hand_step(action: int) -> object:
        return spectrum.spectrum(torch.from_numpy(by_hand.step(action)[2]))

    return {"physics": sim.step, "env": env_step, "physics + spectrum": hand_step,
            "world": world_step}


def measure(steps: int, rounds: int, surface: str) -> dict[str, dict[str, float]]:
    """Median ms per primitive of each path over ``rounds`` interleaved rounds, in wall time
    (``wall``) and in CPU time (``cpu``)."""
    paths = _paths(surface)
    actions = np.random.default_rng(0).integers(8, size=steps).tolist()
    times: dict[str, dict[str, list[float]]] = {"wall": {n: [] for n in PATHS},
                                                "cpu": {n: [] for n in PATHS}}
    for round_ in range(rounds + 1):
        for name in PATHS:
            step = paths[name]
            wall, cpu = time.perf_counter(), time.process_time()
            for action in actions:
                step(int(action))
            if round_ > 0:  # round 0 warms up
                times["wall"][name].append((time.perf_counter() - wall) / steps * 1e3)
                times["cpu"][name].append((time.process_time() - cpu) / steps * 1e3)
    return {clock: {name: statistics.median(values) for name, values in by_path.items()}
            for clock, by_path in times.items()}


def report(result: dict[str, dict[str, float]], threads: int, record: BenchmarkRecord) -> None:
    primitive_s = (WINDOW_SAMPLES * STEPS_PER_SAMPLE
                   * finger_config(FingerWorldConfig()).geometry.timestep_s)
    wall, cpu = result["wall"], result["cpu"]
    print(f"torch threads {threads}:")
    for name in PATHS:
        print(f"  {name:<19} {wall[name]:6.2f} ms wall ({primitive_s / wall[name] * 1e3:5.1f}x "
              f"real time), {cpu[name]:6.2f} ms CPU a primitive")
        record.add(f"threads {threads}: {name}, wall time a primitive", wall[name], "ms")
        record.add(f"threads {threads}: {name}, CPU time a primitive", cpu[name], "ms")
        record.add(f"threads {threads}: {name}, real-time factor", primitive_s / wall[name] * 1e3,
                   "x")
    for clock, ms in (("CPU", cpu), ("wall", wall)):
        overhead = ms["world"] - ms["physics + spectrum"]
        print(f"  {clock}: env overhead (world - physics - spectrum) {overhead:.2f} ms = "
              f"{100 * overhead / ms['physics']:.1f}% of the physics step (target <= 10%); "
              f"the spectrum {ms['physics + spectrum'] - ms['physics']:.2f} ms; the bare "
              f"SimulatedFingerEnv over the physics {ms['env'] - ms['physics']:.2f} ms")
        # The overhead is quoted by CPU time (the steadier measure on a shared machine); the
        # wall clock's is recorded beside it, held to the same bound.
        record.add(f"threads {threads}: env overhead by {clock} time, share of the physics step",
                   100 * overhead / ms["physics"], "%", ("<=", 10))


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--steps", type=int, default=40, help="primitives per path and round")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--surface", default="grating320")
    add_json_options(parser)
    args = parser.parse_args()
    if args.steps < 1 or args.rounds < 1:
        raise SystemExit("--steps and --rounds must be >= 1")
    record = BenchmarkRecord("finger_sim", args)
    default_threads = torch.get_num_threads()
    if default_threads > 1:
        threads_module.AUTO_ONE_THREAD = False  # measure at torch's default first
        report(measure(args.steps, args.rounds, args.surface), default_threads, record)
    threads_module.AUTO_ONE_THREAD = True
    torch.set_num_threads(1)  # never back to more: see tactile_rl.threads
    report(measure(args.steps, args.rounds, args.surface), 1, record)
    record.write()


if __name__ == "__main__":
    main()
