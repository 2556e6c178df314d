"""Curious-agent speed: episodes per second of one agent (B = 1), k = 4, on the chain walk,
and agent-episodes per second of a batch of B agents on the same engine.

An episode is everything: 25 primitive steps through the call stack, then the model update,
the abstractor update and LSPI for all 6 modules. Medians over several runs, at torch's
default thread count and at one thread.

Run: ``python benchmarks/agent.py``.
"""

from __future__ import annotations

import statistics
import time

import torch

from envs.chain_walk import ChainWalk
from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent


def episodes_per_second(seed: int, size: int = 1, episodes: int = 200) -> float:
    """Agent-episodes per second of ``size`` agents learning together."""
    seeds = [seed * 1000 + b for b in range(size)]
    abstractor = EqualDivision(4, batch_shape=[size]) if size > 1 else EqualDivision(4)
    agent = CuriousAgent(20, 2, AgentConfig(k=4), abstractor, seeds=seeds, learn_key="state")
    world = ChainWalk(seeds=[s + 1_000_003 for s in seeds])
    agent.run_episode(world)  # compiled kernels are loaded on the first call
    start = time.perf_counter()
    for _ in range(episodes):
        agent.run_episode(world)
    return size * episodes / (time.perf_counter() - start)


def main() -> None:
    for threads in (torch.get_num_threads(), 1):
        torch.set_num_threads(threads)
        rates = [episodes_per_second(seed) for seed in range(5)]
        print(f"{threads} torch thread(s): single agent, k = 4, chain walk: "
              f"{statistics.median(rates):.0f} episodes/s (median of 5 runs of 200 episodes; "
              f"min {min(rates):.0f}, max {max(rates):.0f}; target >= 1000)", flush=True)
        batch = [episodes_per_second(seed, size=100, episodes=40) for seed in range(3)]
        print(f"{threads} torch thread(s): 100 agents, k = 4: {statistics.median(batch):.0f} "
              f"agent-episodes/s (median of 3 runs of 40 episodes)", flush=True)


if __name__ == "__main__":
    main()
