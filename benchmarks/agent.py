"""Curious-agent speed (issue 3): episodes per second of one agent, k = 4, chain walk.

An episode is everything: 25 primitive steps through the call stack, then the model update,
the abstractor update and LSPI for all 6 modules. Medians over several 200-episode runs.

Run: ``python benchmarks/agent.py``.
"""

from __future__ import annotations

import statistics
import time

from envs.chain_world import ChainWalkWorld
from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent


def episodes_per_second(seed: int, episodes: int = 200) -> float:
    agent = CuriousAgent(20, 2, AgentConfig(k=4), EqualDivision(4), seed=seed)
    world = ChainWalkWorld(seed=seed)
    start = time.perf_counter()
    for _ in range(episodes):
        agent.run_episode(world)
    return episodes / (time.perf_counter() - start)


def main() -> None:
    rates = [episodes_per_second(seed) for seed in range(5)]
    print(f"single agent, k = 4, chain walk: {statistics.median(rates):.0f} episodes/s "
          f"(median of 5 runs of 200 episodes; min {min(rates):.0f}, max {max(rates):.0f}; "
          f"target >= 200)")


if __name__ == "__main__":
    main()
