"""Figure 5's whole experiment: wall time, CPU time and agent-steps per second; target 30 s.

It runs exactly what ``tactile-rl reproduce fig5`` runs (each agent's repeats as batches of
125 curious agents, pretraining included; by default two processes of one torch thread each,
forked on Linux) and prints the wall time, the CPU time of all its processes (the workers'
included; on a loaded machine the wall time says little), the agent-steps per second and each
agent's own seconds (its units' added up). A second line times the single-agent loop on a
few repeats of the costliest agent (k = 10), so the batched path's gain is measured in the
same run.

Run: ``python benchmarks/fig5.py [--repeats 500] [--workers 2] [--task-epsilon 0.1]
[--json PATH | --no-json]`` (the figures also go to ``benchmarks/results/fig5.json``).
"""

from __future__ import annotations

import argparse
import resource
import time

import torch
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
    record.write()


if __name__ == "__main__":
    main()
