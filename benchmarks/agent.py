"""Curious-agent speed: episodes per second of one agent (B = 1), k = 4, on the chain walk,
against the project's earlier single-agent engine in the same run, and agent-episodes per
second of a batch of B agents.

An episode is everything: 25 primitive steps through the call stack, then the model update,
the abstractor update and LSPI for all 6 modules.

The baseline is the single-agent engine of commit ``2986231`` (the last before the one engine):
the call stack stepped in Python and NumPy, one step at a time, around compiled end-of-episode
updates; it measured about 570 episodes/s alone when it was current. Its tree is taken from
git (``git archive``) into a cache folder and timed in a subprocess with the same Python and
packages, alternating with the current engine, so that both see the same machine. Each rate
is given by the wall clock and by the process's CPU time (which a loaded machine inflates
less). The first block starts at torch's default thread count; the agent sets torch to one
thread at its first episode (``tactile_rl.threads``: measured 1.6x faster at B = 1).

Run: ``python benchmarks/agent.py [--baseline-rev REV] [--no-baseline] [--json PATH | --no-json]``
(the figures also go to ``benchmarks/results/agent.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import torch
from record import BenchmarkRecord, add_json_options

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.envs.chain_walk import ChainWalk

ROOT = Path(__file__).resolve().parent.parent
BASELINE_REV = "2986231"

BASELINE_SCRIPT = """
import json, sys, time
from benchmarks.agent import episodes_per_second  # the old tree's own benchmark function
episodes = int(sys.argv[1])
cpu = time.process_time()
wall = episodes_per_second(int(sys.argv[2]), episodes)
print(json.dumps({"wall": wall, "cpu": episodes / (time.process_time() - cpu)}))
"""


def current_rates(seed: int, size: int = 1, episodes: int = 300) -> dict[str, float]:
    """Agent-episodes per second of ``size`` agents learning together (wall and CPU time),
    after one episode that loads the compiled kernels."""
    seeds = [seed * 1000 + b for b in range(size)]
    abstractor = EqualDivision(4, batch_shape=[size]) if size > 1 else EqualDivision(4)
    agent = CuriousAgent(20, 2, AgentConfig(k=4), abstractor, seeds=seeds, learn_key="state")
    world = ChainWalk(seeds=[s + 1_000_003 for s in seeds])
    agent.run_episode(world)
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(episodes):
        agent.run_episode(world)
    return {"wall": size * episodes / (time.perf_counter() - wall),
            "cpu": size * episodes / (time.process_time() - cpu)}


def baseline_tree(rev: str) -> Path:
    """The project's tree at ``rev``, extracted once into the user's cache folder."""
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "tactile-rl"
    target = cache / f"benchmark-baseline-{rev}"
    if not (target / "tactile_rl").is_dir():
        cache.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=cache) as scratch:
            archive = Path(scratch) / "tree.tar"
            subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), rev],
                           check=True)
            unpacked = Path(scratch) / "tree"
            with tarfile.open(archive) as tar:
                tar.extractall(unpacked, filter="data")
            unpacked.rename(target)
    return target


def baseline_rates(tree: Path, seed: int, episodes: int, threads: int) -> dict[str, float]:
    """The old engine's episodes per second, timed in a subprocess on its own tree."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": str(threads)}
    done = subprocess.run([sys.executable, "-c", BASELINE_SCRIPT, str(episodes), str(seed)],
                          cwd=tree, env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def label(threads: int) -> str:
    """What a block's thread setting means: the agent itself sets torch to one thread at its
    first episode unless ``tactile_rl.threads.AUTO_ONE_THREAD`` is off."""
    return (f"{threads} torch thread(s) at the start" if threads > 1
            else "1 torch thread")


def median_of(runs: list[dict[str, float]], key: str) -> float:
    return statistics.median(run[key] for run in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline-rev", default=BASELINE_REV,
                        help="the commit whose single-agent engine is the baseline")
    parser.add_argument("--no-baseline", action="store_true", help="time the current engine only")
    parser.add_argument("--runs", type=int, default=5)
    add_json_options(parser)
    args = parser.parse_args()
    record = BenchmarkRecord("agent", args)
    tree = None
    if not args.no_baseline:
        tree = baseline_tree(args.baseline_rev)
        print(f"baseline: the single-agent engine of {args.baseline_rev} ({tree}); the first "
              f"run compiles its kernels", flush=True)
        baseline_rates(tree, 0, 3, torch.get_num_threads())  # compile once, untimed
    for threads in dict.fromkeys((torch.get_num_threads(), 1)):  # in order, once each
        torch.set_num_threads(threads)
        ours, old = [], []
        for seed in range(args.runs):  # alternate, so that both see the same machine
            ours.append(current_rates(seed))
            if tree is not None:
                old.append(baseline_rates(tree, seed, 300, threads))
        line = (f"{label(threads)}: single agent, k = 4, chain walk: "
                f"{median_of(ours, 'wall'):.0f} episodes/s by the wall clock, "
                f"{median_of(ours, 'cpu'):.0f} by CPU time (medians of {args.runs} runs of "
                f"300 episodes; target >= 1000)")
        print(line, flush=True)
        name = f"{label(threads)}: single agent, k = 4"
        record.add(f"{name}, wall clock", median_of(ours, "wall"), "episodes/s", (">=", 1000))
        record.add(f"{name}, CPU time", median_of(ours, "cpu"), "episodes/s", (">=", 1000))
        if old:
            print(f"{label(threads)}: the engine of {args.baseline_rev}, alternating: "
                  f"{median_of(old, 'wall'):.0f} episodes/s by the wall clock, "
                  f"{median_of(old, 'cpu'):.0f} by CPU time; ratio "
                  f"{median_of(ours, 'wall') / median_of(old, 'wall'):.2f}x (wall), "
                  f"{median_of(ours, 'cpu') / median_of(old, 'cpu'):.2f}x (CPU); target >= 2x",
                  flush=True)
            name = f"{label(threads)}: the engine of {args.baseline_rev}"
            record.add(f"{name}, wall clock", median_of(old, "wall"), "episodes/s")
            record.add(f"{name}, CPU time", median_of(old, "cpu"), "episodes/s")
            record.add(f"{label(threads)}: ratio to the engine of {args.baseline_rev}, wall "
                       f"clock", median_of(ours, "wall") / median_of(old, "wall"), "x",
                       (">=", 2))
            record.add(f"{label(threads)}: ratio to the engine of {args.baseline_rev}, CPU "
                       f"time", median_of(ours, "cpu") / median_of(old, "cpu"), "x", (">=", 2))
        batch = [current_rates(seed, size=100, episodes=40) for seed in range(3)]
        print(f"{label(threads)}: 100 agents, k = 4: {median_of(batch, 'wall'):.0f} "
              f"agent-episodes/s by the wall clock, {median_of(batch, 'cpu'):.0f} by CPU time "
              f"(medians of 3 runs of 40 episodes)", flush=True)
        name = f"{label(threads)}: 100 agents, k = 4"
        record.add(f"{name}, wall clock", median_of(batch, "wall"), "agent-episodes/s")
        record.add(f"{name}, CPU time", median_of(batch, "cpu"), "agent-episodes/s")
    record.write()


if __name__ == "__main__":
    main()
