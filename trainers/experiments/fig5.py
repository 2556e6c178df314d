"""``tactile-rl reproduce fig5``: skills learned by curiosity make the goal task fast (Fig. 5).

Five agents learn the chain walk's goal task (reach the paper's states 16-20 from state 1,
40 episodes of 25 steps): no modules (the exSkill uses primitives only), explorer only, and
agents with k = 4, 7 and 10 inSkills, each pretrained by 200 curious episodes in its own
repeat with its own seed (the exSkill may use primitives, the explorer and the inSkills).

The measure, per agent and episode: the share of repeats in which the goal was reached in
that episode, i.e. the proportion of the total possible reward (1 per episode: reaching the
goal) collected, as a function of the primitive actions taken so far (episode x 25). The
JSON gives its mean and a 95% confidence interval (Wilson) per episode, and the cumulative
share over episodes 1-10 and 1-40; and what epsilon's module calls cost: the steps per
episode spent inside a module call that epsilon drew, and the success of episodes with and
without such a call; and what the exSkill converged to: its greedy action in the start
state after the task (a primitive, the explorer, an inSkill whose cluster holds a goal state,
or another inSkill). ``--epsilon-actions primitives`` makes every epsilon draw of the task
phase a primitive (the pretraining is the same either way).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import TASK, AgentConfig, CuriousAgent
from tactile_rl.agent.skills import load_skills
from tactile_rl.envs.chain_walk import ChainWalk, ChainWalkConfig
from tactile_rl.trainers.executors import (
    Executor,
    LocalExecutor,
    executor_from_args,
)
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.options.figures import fig5_arguments as add_arguments
from tactile_rl.trainers.units import UnitStore, run_units

AGENTS: dict[str, tuple[int, str]] = {
    "no modules": (0, "primitives"),
    "explorer only": (0, "primitives+explorer"),
    "k=4": (4, "primitives+explorer+inskills"),
    "k=7": (7, "primitives+explorer+inskills"),
    "k=10": (10, "primitives+explorer+inskills"),
}
"""agent -> (pretrained inSkills, the exSkill's action set)."""

CHAIN = ChainWalkConfig()
"""The paper's chain walk (20 states)."""


def agent_batch(config: AgentConfig, seeds: list[int], n_ex_skills: int) -> CuriousAgent:
    abstractor = EqualDivision(config.k, batch_shape=(len(seeds),)) if config.k else None
    return CuriousAgent(CHAIN.n_states, ChainWalk.n_primitives, config, abstractor,
                        n_ex_skills=n_ex_skills, seeds=seeds, learn_key="state")


def pretrain(k: int, repeats: range, episodes: int) -> tuple[CuriousAgent, int]:
    """The curious agents with k inSkills of ``repeats`` after ``episodes`` episodes, each
    with its own seeds; returns the batch and the agent-steps taken."""
    seeds = [10_000 + 97 * r + k for r in repeats]
    agents = agent_batch(AgentConfig(k=k), seeds, n_ex_skills=0)
    world = ChainWalk(CHAIN, seeds=[s + 1_000_003 for s in seeds])
    for _ in range(episodes):
        agents.run_episode(world)
    return agents, len(repeats) * episodes * agents.config.tau_e


def task(name: str, repeats: range, pretrained: CuriousAgent | None, episodes: int,
         epsilon: float, epsilon_actions: str
         ) -> tuple[list[list[int]], list[list[int]], int, dict[str, int]]:
    """The goal task for ``repeats`` of one agent: 1 per episode in which the goal was
    reached; the steps of each episode spent inside epsilon-drawn module calls; the
    agent-steps taken; and what the exSkill's greedy action in the start state is at the end
    (:func:`greedy_start_counts`)."""
    k, actions = AGENTS[name]
    config = AgentConfig(k=k, ex_skill_actions=actions,  # type: ignore[arg-type]
                         ex_skill_epsilon=epsilon,
                         epsilon_actions=epsilon_actions)  # type: ignore[arg-type]
    seeds = [20_000 + r for r in repeats]
    agents = agent_batch(config, seeds, n_ex_skills=1)
    if pretrained is not None:
        load_skills(agents, pretrained.state_dict())
    world = ChainWalk(CHAIN, seeds=[s + 7919 for s in seeds])
    hits = np.zeros((len(repeats), episodes), dtype=np.int64)
    drawn = np.zeros((len(repeats), episodes), dtype=np.int64)
    for e in range(episodes):
        record = agents.run_episode(world, mode=TASK).record
        hits[:, e] = record.goals > 0
        drawn[:, e] = record.in_drawn_call.sum(axis=1)
    return (hits.tolist(), drawn.tolist(), len(repeats) * episodes * config.tau_e,
            greedy_start_counts(agents))


GREEDY_KINDS = ("primitive", "explorer", "goal-region inSkill", "other inSkill")


def greedy_start_actions(agents: CuriousAgent) -> dict[str, float]:
    """The share of agents whose exSkill, greedy, starts from the paper's state 1 with a
    primitive, the explorer, an inSkill whose cluster holds a goal state (by the agent's own
    abstractor), or another inSkill."""
    return {kind: count / agents.size for kind, count in greedy_start_counts(agents).items()}


def greedy_start_counts(agents: CuriousAgent) -> dict[str, int]:
    """How many agents' exSkills start so, by kind (:func:`greedy_start_actions`)."""
    layout = agents.layout
    greedy = agents.policy[:, layout.ex_skill(0), CHAIN.start_state].numpy()
    goal_clusters = np.zeros((agents.size, max(layout.k, 1)), dtype=bool)
    if agents.abstractor is not None:
        goals = torch.tensor(CHAIN.goal_states).expand(agents.size, len(CHAIN.goal_states))
        for b, clusters in enumerate(agents.abstractor(goals).numpy()):
            goal_clusters[b, clusters] = True
    counts = dict.fromkeys(GREEDY_KINDS, 0)
    for b, action in enumerate(greedy.tolist()):
        if layout.is_primitive(action):
            counts["primitive"] += 1
        elif action == layout.explorer_action:
            counts["explorer"] += 1
        elif goal_clusters[b, action - layout.n_primitives]:
            counts["goal-region inSkill"] += 1
        else:
            counts["other inSkill"] += 1
    return counts


UNIT_REPEATS = 125
"""Repeats of one agent that run as one batch (a unit): 500 repeats make 4 units per agent,
20 in all, so two workers (or a cluster) share the figure evenly. The agents of a batch are
independent, so the numbers do not depend on the split (tested)."""

Job = tuple[str, int, int, int, int, float, str]
AgentResult = tuple[list[list[int]], list[list[int]], int, float, dict[str, int]]


def one_agent(job: Job) -> AgentResult:
    """Pretraining (if the agent has inSkills) and the task for the repeats ``first`` to
    ``first + count - 1`` of one agent; returns the hits, the steps in epsilon-drawn calls,
    the agent-steps, the seconds and the exSkill's greedy start actions (counts)."""
    name, first, count, pretrain_episodes, task_episodes, epsilon, epsilon_actions = job
    repeats = range(first, first + count)
    start = time.perf_counter()
    k, _ = AGENTS[name]
    pretrained, steps = pretrain(k, repeats, pretrain_episodes) if k else (None, 0)
    hits, drawn, task_steps, greedy = task(name, repeats, pretrained, task_episodes, epsilon,
                                           epsilon_actions)
    return hits, drawn, steps + task_steps, time.perf_counter() - start, greedy


def experiment(repeats: int, pretrain_episodes: int, task_episodes: int, epsilon: float,
               workers: int = 1, epsilon_actions: str = "all",
               executor: Executor | None = None, store: UnitStore | None = None
               ) -> tuple[dict[str, list[list[int]]], dict[str, list[list[int]]], int,
                          dict[str, float], dict[str, dict[str, float]]]:
    """Figure 5's runs: every agent's hits and steps in epsilon-drawn calls, the agent-steps
    taken in all, each agent's seconds and its exSkill's greedy start actions.

    Each agent's repeats run in batches of at most :data:`UNIT_REPEATS` (the units); with
    ``workers`` > 1 the units run in that many processes of one torch thread each (the
    costliest first). The numbers depend neither on ``workers`` nor on the split.
    ``executor`` runs them instead (e.g. on Ray); with a ``store`` the finished units are
    kept there, and those already in it are not run again. ``seconds`` adds up each agent's
    units.
    """
    names = sorted(AGENTS, key=lambda name: -AGENTS[name][0])  # the costliest first
    units = [(f"{name.replace(' ', '-')}-r{first}-{first + count - 1}",
              (name, first, count, pretrain_episodes, task_episodes, epsilon, epsilon_actions))
             for name in names
             for first in range(0, repeats, UNIT_REPEATS)
             for count in [min(UNIT_REPEATS, repeats - first)]]
    by_key = run_units(one_agent, units, executor or LocalExecutor(workers), store)
    hits: dict[str, list[list[int]]] = {name: [] for name in AGENTS}
    drawn: dict[str, list[list[int]]] = {name: [] for name in AGENTS}
    seconds = dict.fromkeys(AGENTS, 0.0)
    greedy_counts = {name: dict.fromkeys(GREEDY_KINDS, 0) for name in AGENTS}
    steps = 0
    for key, (name, *_) in units:  # in repeat order within each agent
        unit_hits, unit_drawn, unit_steps, unit_seconds, unit_greedy = by_key[key]
        hits[name] += unit_hits
        drawn[name] += unit_drawn
        steps += unit_steps
        seconds[name] += unit_seconds
        for kind, count in unit_greedy.items():
            greedy_counts[name][kind] += count
    greedy = {name: {kind: count / repeats for kind, count in counts.items()}
              for name, counts in greedy_counts.items()}
    return hits, drawn, steps, seconds, greedy


def drawn_calls(hits: list[list[int]], drawn: list[list[int]]) -> dict:
    """What epsilon's module calls cost one agent: steps per episode inside them, and the
    success of episodes with and without one."""
    h, d = np.array(hits), np.array(drawn)
    with_call = d > 0
    return {"steps_in_drawn_calls_per_episode": float(d.mean()),
            "episodes_with_a_drawn_call": float(with_call.mean()),
            "success_with_a_drawn_call": float(h[with_call].mean()) if with_call.any() else None,
            "success_without": float(h[~with_call].mean()) if (~with_call).any() else None}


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


def run(args: argparse.Namespace) -> int:
    repeats, pretrain_episodes, task_episodes = ((3, 10, 5) if args.quick
                                                 else (args.repeats, 200, 40))
    if repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {repeats}")
    if not 0.0 <= args.task_epsilon <= 1.0:
        raise ValueError(f"--task-epsilon must be in [0, 1], got {args.task_epsilon}")
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    workers = 1 if args.quick else args.workers
    executor = executor_from_args(args) if args.ray else LocalExecutor(workers)
    stem = f"fig5-eps{args.task_epsilon:g}"
    if args.epsilon_actions != "all":
        stem += f"-{args.epsilon_actions}"
    store = UnitStore(args.out / f"{stem}.units",
                      {"repeats": repeats, "pretrain_episodes": pretrain_episodes,
                       "task_episodes": task_episodes, "task_epsilon": args.task_epsilon,
                       "epsilon_actions": args.epsilon_actions}, args.resume)
    start = time.perf_counter()
    hits, drawn, steps, per_agent, greedy = experiment(
        repeats, pretrain_episodes, task_episodes, args.task_epsilon, workers,
        args.epsilon_actions, executor, store)
    seconds = time.perf_counter() - start
    data = {"repeats": repeats, "pretrain_episodes": pretrain_episodes,
            "task_episodes": task_episodes, "task_epsilon": args.task_epsilon,
            "epsilon_actions": args.epsilon_actions,
            "steps_per_episode": 25, "wall_time_s": seconds, "agent_steps": steps,
            "workers": workers, "seconds_per_agent": per_agent,
            "agents": {name: summarise(h) for name, h in hits.items()},
            "drawn_calls": {name: drawn_calls(hits[name], drawn[name]) for name in hits},
            "ex_skill_greedy_in_state_1": greedy}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{stem}.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / f"{stem}.png")
    for name, summary in data["agents"].items():
        print(f"fig5 ({stem}): {name:13s} episodes 1-10: {summary['cumulative_1_10']:.3f} "
              f"all: {summary['cumulative_all']:.3f} first episode: {summary['mean'][0]:.3f}")
    for name, shares in greedy.items():
        print(f"fig5 ({stem}): {name:13s} the exSkill's greedy action in state 1 after "
              f"{task_episodes} episodes: " + ", ".join(f"{kind} {share:.2f}"
                                                         for kind, share in shares.items()))
    print(f"fig5: {repeats} repeats in {seconds:.1f} s ({steps / seconds:,.0f} agent-steps/s); "
          f"wrote {args.out / (stem + '.png')}")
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
    reading = data.get("epsilon_actions", "all")
    ax.set_title(f"goal task, {data['repeats']} repeats, task epsilon {data['task_epsilon']}, "
                 f"epsilon draws {'primitives' if reading == 'primitives' else 'any action'}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
