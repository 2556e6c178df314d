"""Figure 5's whole experiment: wall time, CPU time and agent-steps per second; target 30 s.

It runs exactly what ``tactile-rl reproduce fig5`` runs (each agent's repeats as batches of
125 curious agents, pretraining included; by default two processes of one torch thread each,
forked on Linux) and prints the wall time, the CPU time of all its processes (the workers'
included; on a loaded machine the wall time says little), the agent-steps per second and each
agent's own seconds (its units' added up). A second line times the single-agent loop on a
few repeats of the costliest agent (k = 10), so the batched path's gain is measured in the
same run.

``--base-rev REV`` (issue 24: "no slower than the commit before") then times the same
experiment on this tree and on the tree at REV (``git archive``, laid out as installed:
``envs/`` and ``trainers/`` inside ``tactile_rl/``), each in its own process, alternating,
``--base-rounds`` times, and checks that both give the same Figure 5 counts.

Run: ``python benchmarks/fig5.py [--repeats 500] [--workers 2] [--task-epsilon 0.1]
[--base-rev REV] [--json PATH | --no-json]`` (the figures also go to
``benchmarks/results/fig5.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import torch
from agent import baseline_tree
from record import BenchmarkRecord, add_json_options

from tactile_rl.agent import TASK, AgentConfig
from tactile_rl.trainers.experiments.fig5 import experiment
from tactile_rl.trainers.exploitation import ExploitConfig, task_agent
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.run_factory import build


def single_agent_seconds(repeats: int, epsilon: float) -> float:
    """Seconds per repeat of the k = 10 agent with the single-agent loop (200 curious
    episodes, then 40 task episodes)."""
    start = time.perf_counter()
    for repeat in range(repeats):
        config = RunConfig(episodes=200, seed=repeat, agent=AgentConfig(k=10))
        agent, world = build(config)
        for _ in range(200):
            agent.run_episode(world)
        skills = {"config": config.to_dict(), "agent": agent.state_dict()}
        task = ExploitConfig(episodes=40, seed=repeat,
                             ex_skill_actions="primitives+explorer+inskills",
                             ex_skill_epsilon=epsilon)
        task_agent_, task_world = task_agent(task, skills)
        for _ in range(40):
            task_agent_.run_episode(task_world, mode=TASK)
    return (time.perf_counter() - start) / repeats


TIMED_SCRIPT = """
import hashlib, json, resource, sys, time
import torch
from tactile_rl.trainers.experiments.fig5 import experiment
torch.set_num_threads(1)
def cpu():
    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
start, used = time.perf_counter(), cpu()
curious, scratch, steps, _, _ = experiment(int(sys.argv[1]), 200, 40, float(sys.argv[2]),
                                           int(sys.argv[3]))
wall, used = time.perf_counter() - start, cpu() - used
counts = hashlib.sha256(json.dumps([curious, scratch], sort_keys=True).encode()).hexdigest()
print(json.dumps({"wall": wall, "cpu": used, "counts": counts}))
"""


def installed_layout(tree: Path) -> Path:
    """``tree``'s sources as the wheel installs them (``envs/`` and ``trainers/`` inside
    ``tactile_rl/``), as symbolic links beside it; the folder to put on PYTHONPATH."""
    staged = tree.with_name(tree.name + "-installed")
    package = staged / "tactile_rl"
    if not package.is_dir():
        package.mkdir(parents=True)
        for entry in (tree / "tactile_rl").iterdir():
            (package / entry.name).symlink_to(entry)
        (package / "envs").symlink_to(tree / "envs")
        (package / "trainers").symlink_to(tree / "trainers")
    return staged


def timed_in_process(pythonpath: Path | None, repeats: int, epsilon: float,
                     workers: int) -> dict[str, float | str]:
    """Figure 5's experiment in a new process (on the tree at ``pythonpath``, or the
    installed one): wall and CPU seconds, and a hash of its counts."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    done = subprocess.run([sys.executable, "-c", TIMED_SCRIPT, str(repeats), str(epsilon),
                           str(workers)], env=env, check=True, capture_output=True, text=True,
                          cwd=pythonpath or Path.cwd())
    return json.loads(done.stdout.strip().splitlines()[-1])


def cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the workers), user + system."""
    own, children = (resource.getrusage(who) for who in (resource.RUSAGE_SELF,
                                                          resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=500)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--task-epsilon", type=float, default=0.1)
    parser.add_argument("--single-repeats", type=int, default=3,
                        help="repeats of the single-agent comparison (0: skip it)")
    parser.add_argument("--base-rev", default=None,
                        help="also time the experiment at this commit, alternating")
    parser.add_argument("--base-rounds", type=int, default=2)
    add_json_options(parser)
    args = parser.parse_args()
    record = BenchmarkRecord("fig5", args)
    torch.set_num_threads(1)
    start, cpu = time.perf_counter(), cpu_seconds()
    _, _, steps, per_agent, _ = experiment(args.repeats, 200, 40, args.task_epsilon,
                                           args.workers)
    seconds, cpu = time.perf_counter() - start, cpu_seconds() - cpu
    print(f"fig5, {args.repeats} repeats, {args.workers} worker(s): {seconds:.1f} s wall "
          f"(target 30 s), {steps / seconds:,.0f} agent-steps/s; {cpu:.1f} CPU s in all "
          f"processes, so at least {cpu / args.workers:.1f} s on {args.workers} idle cores")
    record.add("wall time", seconds, "s", ("<=", 30))
    record.add("agent-steps per second", steps / seconds, "agent-steps/s")
    record.add("CPU time in all processes", cpu, "s")
    for name, agent_seconds in per_agent.items():
        record.add(f"agent {name}, its units' seconds added up", agent_seconds, "s")
    print("  per agent (s): " + ", ".join(f"{name} {s:.1f}" for name, s in per_agent.items()))
    if args.single_repeats:
        single = single_agent_seconds(args.single_repeats, args.task_epsilon)
        batched = per_agent["k=10"] / args.repeats
        print(f"  k=10 per repeat: single-agent loop {single:.2f} s, batched {batched:.3f} s "
              f"({single / batched:.1f}x)")
        record.add("k=10 per repeat, single-agent loop", single, "s")
        record.add("k=10 per repeat, batched", batched, "s")
    if args.base_rev:
        compare_with_base(args, record)
    record.write()


def compare_with_base(args: argparse.Namespace, record: BenchmarkRecord) -> None:
    """This tree against ``--base-rev`` in the same run: each round times both, the base
    first (its first round also compiles its kernels, so the best round counts)."""
    base = installed_layout(baseline_tree(args.base_rev))
    times: dict[str, list[dict[str, float | str]]] = {"base": [], "this": []}
    for _ in range(args.base_rounds):
        for name, path in (("base", base), ("this", None)):
            times[name].append(timed_in_process(path, args.repeats, args.task_epsilon,
                                                args.workers))
    best = {name: min(float(t["wall"]) for t in runs) for name, runs in times.items()}
    cpu = {name: min(float(t["cpu"]) for t in runs) for name, runs in times.items()}
    same = len({t["counts"] for runs in times.values() for t in runs}) == 1
    print(f"  against {args.base_rev}: best of {args.base_rounds}, {best['base']:.1f} s wall / "
          f"{cpu['base']:.1f} CPU s there, {best['this']:.1f} s / {cpu['this']:.1f} CPU s "
          f"here ({cpu['base'] / cpu['this']:.2f}x in CPU time); the same counts: {same}")
    record.add(f"wall time at {args.base_rev} (best of {args.base_rounds})", best["base"], "s")
    record.add(f"wall time here (best of {args.base_rounds})", best["this"], "s")
    record.add(f"CPU time at {args.base_rev}", cpu["base"], "s")
    record.add("CPU time here", cpu["this"], "s")
    record.add(f"CPU time ratio {args.base_rev} / here", cpu["base"] / cpu["this"], "x",
               (">=", 1.0))
    record.add("the same Figure 5 counts as the base", int(same), "bool", (">=", 1))


if __name__ == "__main__":
    main()
