"""Stepping a gymnasium env the project did not write (``--env gym:FrozenLake-v1``), one torch
thread: the world's step (TorchRL's ``step`` on B gymnasium envs in lockstep, its partial
``maybe_reset`` when a member's episode ended, and the world's own work) per step at B = 1
and per agent-step at B = 32, against
the raw gymnasium step (``env.step`` and a reset when an episode ends) and TorchRL's own
``GymEnv.step_and_maybe_reset`` for reference; then whole curious episodes (the agent's
decisions, the world and the end-of-episode updates) per agent-step.

The world steps with uniformly drawn actions; the figures are medians of ``--runs`` blocks.

Run: ``python benchmarks/foreign_env.py [--steps 3000] [--runs 5] [--json PATH | --no-json]``
(the figures also go to ``benchmarks/results/foreign_env.json``).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium
import numpy as np
import torch
from record import BenchmarkRecord, add_json_options

from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.envs.gym.config import GymConfig
from tactile_rl.envs.gym.world import build_gym

ENV = "FrozenLake-v1"
TARGET_B1_US = 400.0
TARGET_B32_US = 60.0


def median_us(block: Callable[[], float], runs: int) -> float:
    """The median over ``runs`` of ``block()`` (microseconds per unit)."""
    return statistics.median(block() for _ in range(runs))


def raw_gymnasium(steps: int) -> float:
    env = gymnasium.make(ENV)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 4, steps).tolist()
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / steps * 1e6


def torchrl_gym_env(steps: int) -> float:
    from torchrl.envs import GymEnv

    env = GymEnv(ENV)
    env.set_seed(0)
    root = env.reset()
    actions = [env.action_spec.rand() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        root.set("action", action)
        _, root = env.step_and_maybe_reset(root)
    return (time.perf_counter() - start) / steps * 1e6


def world_step(size: int, steps: int) -> float:
    """Microseconds per agent-step of the world's ``step`` for ``size`` members."""
    world = build_gym(GymConfig(ENV), "", 0, list(range(size)), 0).world
    world.reset(np.arange(size))
    actions = np.random.default_rng(0).integers(0, 4, (steps, size))
    start = time.perf_counter()
    for action in actions:
        world.step(action)
    return (time.perf_counter() - start) / (steps * size) * 1e6


def agent_episodes(size: int, episodes: int) -> float:
    """Microseconds per agent-step of whole curious episodes (k = 4, tau_e = 100)."""
    seeds = list(range(size))
    parts = build_gym(GymConfig(ENV), "", 4, seeds, 0)
    config = AgentConfig(k=4, tau_e=100)
    agent = CuriousAgent(parts.n_states, parts.n_primitives, config, parts.abstractor,
                         seeds=seeds, sensor_key=parts.sensor_key, learn_key=parts.learn_key)
    agent.run_episode(parts.world)  # loads the compiled kernels
    start = time.perf_counter()
    for _ in range(episodes):
        agent.run_episode(parts.world)
    return (time.perf_counter() - start) / (episodes * size * config.tau_e) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps per timed block (B = 1)")
    parser.add_argument("--runs", type=int, default=5, help="timed blocks per figure")
    add_json_options(parser)
    args = parser.parse_args()
    torch.set_num_threads(1)
    record = BenchmarkRecord("foreign_env", args)
    steps, runs = args.steps, args.runs
    world_step(1, 50), world_step(32, 5)  # warm up (imports, first resets)
    figures = [
        ("raw gymnasium step, B = 1", median_us(lambda: raw_gymnasium(steps), runs), None,
         "FrozenLake-v1's own env.step (and reset), for reference"),
        ("TorchRL GymEnv.step_and_maybe_reset, B = 1",
         median_us(lambda: torchrl_gym_env(steps), runs), None,
         "TorchRL's own wrapper, for reference"),
        ("world step, B = 1", median_us(lambda: world_step(1, steps), runs),
         ("<=", TARGET_B1_US), "TorchRLWorld.step: TorchRL's step and the world's own work"),
        ("world step per agent-step, B = 32",
         median_us(lambda: world_step(32, max(steps // 32, 50)), runs),
         ("<=", TARGET_B32_US), "32 members in lockstep, per member"),
        ("curious episode per agent-step, B = 1",
         median_us(lambda: agent_episodes(1, 20), runs), None,
         "k = 4, tau_e = 100: decisions, world, model, abstractor and LSPI updates"),
        ("curious episode per agent-step, B = 32",
         median_us(lambda: agent_episodes(32, 3), runs), None,
         "the same for 32 agents in lockstep, per agent"),
    ]
    for name, value, target, note in figures:
        met = "" if target is None else f" (target {target[0]} {target[1]:g} us)"
        print(f"{name}: {value:.1f} us{met}", flush=True)
        record.add(name, value, "us", target, note)
    record.write()


if __name__ == "__main__":
    main()
