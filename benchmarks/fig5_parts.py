"""Where Figure 5's time goes: the parts of a pretraining agent-episode, in microseconds.

Figure 5's cost is its curious pretraining (k = 4, 7 and 10 inSkills, 200 episodes per repeat)
and its task episodes, and both run the same parts per episode. This script pretrains one
unit of Figure 5 (125 agents, the seeds of its first repeats) per k in this process, at one
torch thread as the workers run, and times each part where the agent calls it:

* ``episode``: the compiled call-stack episode (``EpisodeRunner.run``),
* ``model update``: the samples applied to the model and its long-term reward (Eq. 10),
  of which ``long-term reward`` is that kernel alone,
* ``module solver``: the compiled policy iteration of every module
  (``tactile_rl.kernels.module_solver.solve_agents``), with its mean policy-iteration steps
  per module over the run,
* ``total``: the whole ``run_episode`` (the rest is Python between the parts).

A row with 2 agents (whose models stay in the cache) beside the 125 shows how much of a
batched agent-episode is spent waiting for memory.

Run: ``python benchmarks/fig5_parts.py [--episodes 200] [--agents 125] [--json PATH |
--no-json]`` (the figures also go to ``benchmarks/results/fig5_parts.json``).
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from record import BenchmarkRecord, add_json_options

import tactile_rl.agent.agent as agent_module
import tactile_rl.agent.engine as engine_module
import tactile_rl.agent.solve as solve_module
import tactile_rl.markov_model as model_module
from tactile_rl.trainers.experiments import fig5


@contextmanager
def timed(owner: Any, name: str, part: str, seconds: dict[str, float],
          after: Callable[[tuple[Any, ...]], None] | None = None) -> Iterator[None]:
    """Replace ``owner.name`` by a wrapper that adds its seconds to ``seconds[part]`` (and
    calls ``after`` with its arguments once it returns), for the block's duration."""
    original = getattr(owner, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        result = original(*args, **kwargs)
        seconds[part] += time.perf_counter() - start
        if after is not None:
            after(args)
        return result

    setattr(owner, name, wrapper)
    try:
        yield
    finally:
        setattr(owner, name, original)


def parts(k: int, agents: int, episodes: int) -> tuple[dict[str, float], float]:
    """Seconds per part over ``episodes`` curious episodes of ``agents`` agents with k
    inSkills, and the mean policy-iteration steps per module."""
    fig5.pretrain(k, range(2), 2)  # compile (or load the compiled kernels) first
    seconds: dict[str, float] = defaultdict(float)
    steps: list[float] = []

    def count_steps(args: tuple[Any, ...]) -> None:
        steps.append(float(np.mean(args[-2])))  # solve_agents' iterations_out [n, M]

    with timed(solve_module, "solve_agents", "module solver", seconds, count_steps), \
            timed(model_module.kernel, "update_long_term_reward", "long-term reward", seconds), \
            timed(model_module.AugmentedMarkovModel, "update_arrays", "model update", seconds), \
            timed(engine_module.EpisodeRunner, "run", "episode", seconds), \
            timed(agent_module.CuriousAgent, "run_episode", "total", seconds):
        fig5.pretrain(k, range(agents), episodes)
    return seconds, float(np.mean(steps))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--agents", type=int, default=fig5.UNIT_REPEATS)
    add_json_options(parser)
    args = parser.parse_args()
    record = BenchmarkRecord("fig5_parts", args)
    torch.set_num_threads(1)
    rows = [(4, args.agents), (7, args.agents), (10, args.agents), (10, 2)]
    names = ("total", "module solver", "model update", "long-term reward", "episode")
    print(f"us per agent-episode, {args.episodes} curious episodes, 1 torch thread")
    print(f"{'k':>3} {'agents':>6} " + " ".join(f"{name:>16}" for name in names)
          + f" {'PI steps/module':>16}")
    for k, agents in rows:
        seconds, steps = parts(k, agents, args.episodes)
        scale = 1e6 / (agents * args.episodes)
        print(f"{k:>3} {agents:>6} "
              + " ".join(f"{seconds[name] * scale:16.1f}" for name in names)
              + f" {steps:16.2f}")
        for name in names:
            record.add(f"k = {k}, {agents} agents: {name}", seconds[name] * scale,
                       "us/agent-episode")
        record.add(f"k = {k}, {agents} agents: policy-iteration steps per module", steps,
                   "steps")
    record.write()


if __name__ == "__main__":
    main()
