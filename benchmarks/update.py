"""Between-episode update time on the simulated finger (issue 7): target <= 10 ms.

The update is everything :meth:`tactile_rl.agent.CuriousAgent.end_episode` does after an
episode: the Markov model's update with the episode's samples, the abstractor's (k-means on
the last 500 spectra, warm-started) and LSPI for all 7 modules (5 inSkills, the explorer,
the progressor) on the 36-state finger model. It is timed around the real ``end_episode``
of real finger exploration episodes (coarse textile, Table 1's finger parameters), whose
world is the one training uses, ``TorchRLWorld(TransformedEnv(SimulatedFingerEnv,
SpectrumTransform))``; each part is timed by wrapping the agent's own methods. The first
``--warmup`` episodes are left out (their k-means starts from k-means++ and the buffer is
still filling). It runs at torch's default threads (the library's switch to one thread for
small work, :mod:`tactile_rl.threads`, held off), then at 1 thread.

Run: ``python benchmarks/update.py [--episodes 100] [--abstractor kmeans|autoencoder]
[--json PATH | --no-json]`` (the figures also go to ``benchmarks/results/update.json``).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import torch
from record import BenchmarkRecord, add_json_options

from tactile_rl import threads as threads_module
from tactile_rl.agent import AgentConfig
from tactile_rl.envs.finger_world import FingerWorldConfig
from tactile_rl.trainers.cli import quiet_libraries
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.run_factory import build


def _timed(store: list[float], function: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            store.append(time.perf_counter() - start)
    return wrapper


def measure(episodes: int, warmup: int, surface: str, abstractor: str,
            seed: int = 0) -> dict[str, float]:
    """Median milliseconds of the whole update and of its parts."""
    config = RunConfig(env="finger-sim", episodes=episodes, seed=seed,
                       agent=AgentConfig.finger(), abstractor=abstractor,
                       finger=FingerWorldConfig(surface=surface))
    agent, world = build(config)
    parts: dict[str, list[float]] = {"model": [], "abstractor": [], "lspi": []}
    for owner, method, part in ((agent.model, "update_arrays", "model"),
                                (agent.abstractor, "update", "abstractor"),
                                (agent, "solve", "lspi")):
        setattr(owner, method, _timed(parts[part], getattr(owner, method)))
    total: list[float] = []
    for _ in range(episodes):
        tried = agent.model.recorded()
        record = agent.runner.run(world, agent.layout.progressor, agent.q.numpy(), tried,
                                  agent.config.epsilon, agent.streams, agent.abstractor,
                                  agent.sensor_key, agent.learn_key)
        start = time.perf_counter()
        agent.end_episode(record)
        total.append(time.perf_counter() - start)
    kept = slice(warmup, None)
    result = {"update": statistics.median(total[kept]) * 1e3}
    for name, times in parts.items():
        result[name] = statistics.median(times[kept]) * 1e3
    result["update_max"] = max(total[kept]) * 1e3
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--surface", default="coarse-textile")
    parser.add_argument("--abstractor", default="kmeans", choices=("kmeans", "autoencoder"))
    add_json_options(parser)
    args = parser.parse_args()
    quiet_libraries()  # TorchRL's INFO lines off stdout, as the command line does
    if not 0 <= args.warmup < args.episodes:
        raise SystemExit(f"--warmup must be in [0, --episodes), got {args.warmup}")
    record = BenchmarkRecord("update", args)
    default_threads = torch.get_num_threads()
    for threads in dict.fromkeys((default_threads, 1)):  # in order, once each
        threads_module.AUTO_ONE_THREAD = threads == 1
        if threads == 1:  # never set more than one: see tactile_rl.threads
            torch.set_num_threads(1)
        r = measure(args.episodes, args.warmup, args.surface, args.abstractor)
        print(f"finger ({args.surface}, {args.abstractor}, k = 5), torch threads {threads}: "
              f"between-episode update {r['update']:.2f} ms median over episodes "
              f"{args.warmup + 1}-{args.episodes} (model {r['model']:.2f} ms, abstractor "
              f"{r['abstractor']:.2f} ms, LSPI for all modules {r['lspi']:.2f} ms; max "
              f"{r['update_max']:.2f} ms; target <= 10 ms)", flush=True)
        name = f"threads {threads}"
        record.add(f"{name}: between-episode update, median", r["update"], "ms", ("<=", 10))
        record.add(f"{name}: of it the model update", r["model"], "ms")
        record.add(f"{name}: of it the abstractor ({args.abstractor})", r["abstractor"], "ms")
        record.add(f"{name}: of it LSPI for all modules", r["lspi"], "ms")
        record.add(f"{name}: between-episode update, max", r["update_max"], "ms")
    record.write()


if __name__ == "__main__":
    main()
