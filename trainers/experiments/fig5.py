"""``tactile-rl reproduce fig5``: skills learned by curiosity make the goal task fast (Fig. 5).

Five agents learn the chain walk's goal task (reach the paper's states 16-20 from state 1,
40 episodes of 25 steps): no modules (the exSkill uses primitives only), explorer only, and
agents with k = 4, 7 and 10 inSkills, each pretrained by 200 curious episodes in its own
repeat with its own seed (the exSkill may use primitives, the explorer and the inSkills).

The measure, per agent and episode: the share of repeats in which the goal was reached in
that episode, i.e. the proportion of the total possible reward (1 per episode: reaching the
goal) collected, as a function of the primitive actions taken so far (episode x 25). The
JSON gives its mean and a 95% confidence interval (Wilson) per episode, and the cumulative
share over episodes 1-10 and 1-40.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch

from tactile_rl.agent import AgentConfig
from trainers.experiments import run_as_script
from trainers.exploit import ExploitConfig, exploit
from trainers.explore import RunConfig, build

AGENTS: dict[str, tuple[int, str]] = {
    "no modules": (0, "primitives"),
    "explorer only": (0, "primitives+explorer"),
    "k=4": (4, "primitives+explorer+inskills"),
    "k=7": (7, "primitives+explorer+inskills"),
    "k=10": (10, "primitives+explorer+inskills"),
}
"""agent -> (pretrained inSkills, the exSkill's action set)."""


def one_repeat(job: tuple[str, int, int, int, float]) -> list[int]:
    """One repeat of one agent: 1 per task episode in which the goal was reached."""
    name, repeat, pretrain_episodes, task_episodes, epsilon = job
    k, actions = AGENTS[name]
    skills = None
    if k:
        config = RunConfig(episodes=pretrain_episodes, seed=10_000 + 97 * repeat + k,
                           checkpoint_every=pretrain_episodes, agent=AgentConfig(k=k))
        agent, world = build(config)
        for _ in range(pretrain_episodes):
            agent.run_episode(world)
        skills = {"config": config.to_dict(), "agent": agent.state_dict()}
    task = ExploitConfig(episodes=task_episodes, seed=20_000 + repeat, inskills=0,
                         ex_skill_actions=actions,  # type: ignore[arg-type]
                         ex_skill_epsilon=epsilon)
    return [int(row["goals"] > 0) for row in exploit(task, skills=skills)]


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a proportion."""
    if n == 0:
        return (0.0, 0.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (centre - half, centre + half)


def summarise(hits: list[list[int]], by: int = 10) -> dict:
    n, episodes = len(hits), len(hits[0])
    per_episode = [sum(h[e] for h in hits) for e in range(episodes)]
    first = [sum(h[:by]) for h in hits]
    total = [sum(h) for h in hits]
    return {
        "mean": [s / n for s in per_episode],
        "ci95": [wilson(s, n) for s in per_episode],
        f"cumulative_1_{by}": sum(first) / (n * by),
        f"cumulative_1_{by}_ci95": wilson(sum(first), n * by),
        "cumulative_all": sum(total) / (n * episodes),
        "cumulative_all_ci95": wilson(sum(total), n * episodes),
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=500)
    parser.add_argument("--quick", action="store_true",
                        help="2 repeats, 10 pretraining episodes, 5 task episodes, one "
                             "process (for tests)")
    parser.add_argument("--task-epsilon", type=float, default=0.1,
                        help="epsilon of every module in the task (the paper: 0.1)")
    parser.add_argument("--workers", type=int, default=2, help="processes")
    parser.add_argument("--out", type=Path, default=Path("figures"))


def run(args: argparse.Namespace) -> int:
    repeats, pretrain, task = (2, 10, 5) if args.quick else (args.repeats, 200, 40)
    workers = 1 if args.quick else args.workers
    if repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {repeats}")
    if not 0.0 <= args.task_epsilon <= 1.0:
        raise ValueError(f"--task-epsilon must be in [0, 1], got {args.task_epsilon}")
    jobs = [(name, r, pretrain, task, args.task_epsilon) for name in AGENTS
            for r in range(repeats)]
    start = time.perf_counter()
    if workers > 1:
        # One torch thread per worker: two processes of two threads each contend for the two
        # cores and made every small op about 10x slower (measured).
        with multiprocessing.get_context("spawn").Pool(
                workers, initializer=torch.set_num_threads, initargs=(1,)) as pool:
            results = pool.map(one_repeat, jobs, chunksize=max(1, len(jobs) // 64))
    else:
        results = [one_repeat(job) for job in jobs]
    seconds = time.perf_counter() - start
    by_agent = {name: results[i * repeats:(i + 1) * repeats] for i, name in enumerate(AGENTS)}
    data = {"repeats": repeats, "pretrain_episodes": pretrain, "task_episodes": task,
            "task_epsilon": args.task_epsilon, "steps_per_episode": 25,
            "wall_time_s": seconds, "workers": workers,
            "agents": {name: summarise(hits) for name, hits in by_agent.items()}}
    args.out.mkdir(parents=True, exist_ok=True)
    stem = f"fig5-eps{args.task_epsilon:g}"
    (args.out / f"{stem}.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / f"{stem}.png")
    for name, summary in data["agents"].items():
        print(f"fig5 ({stem}): {name:13s} episodes 1-10: {summary['cumulative_1_10']:.3f} "
              f"all: {summary['cumulative_all']:.3f} first episode: {summary['mean'][0]:.3f}")
    print(f"fig5: {repeats} repeats in {seconds:.1f} s; wrote {args.out / (stem + '.png')}")
    return 0


def plot(data: dict, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, summary in data["agents"].items():
        steps = [(e + 1) * data["steps_per_episode"] for e in range(len(summary["mean"]))]
        low = [c[0] for c in summary["ci95"]]
        high = [c[1] for c in summary["ci95"]]
        ax.plot(steps, summary["mean"], label=name)
        ax.fill_between(steps, low, high, alpha=0.2)
    ax.set_xlabel("primitive actions taken")
    ax.set_ylabel("share of the possible reward")
    ax.set_title(f"goal task, {data['repeats']} repeats, task epsilon {data['task_epsilon']}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
