"""Skills reused on an env's own task: ``exploit --task env-reward`` on gymnasium envs.

For each env and seed, a curious agent (k inSkills, the explorer, the progressor) first
explores the env for ``--explore-episodes`` episodes; then the env's own task (its reward and
termination) is learned for ``--episodes`` episodes by three agents:

- ``skills``: the exSkill over the explored agent's modules (its primitives, the explorer
  and the inSkills it may call), its model and inSkills carried over;
- ``primitives``: from scratch, an exSkill with the primitives only;
- ``primitives+explorer``: from scratch, an exSkill that may also call an (untrained)
  explorer, the paper's "explorer only" agent.

Every run goes through the one run loop (:mod:`tactile_rl.trainers.run_loop`), in memory.
Reported per env and agent: the mean reward per episode over the first 10 and over all
episodes, with 95% intervals over the seeds (Student's t). Writes ``env-reward.json`` and
``env-reward.png``, and prints the table as Markdown.

Run: ``tactile-rl reproduce env-reward [--seeds 10] [--explore-episodes 100]``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from typing import Any

from tactile_rl.agent import AgentConfig
from tactile_rl.envs.gym.config import GymConfig
from tactile_rl.trainers import run_loop
from tactile_rl.trainers.executors import executor_from_args
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.exploitation import ExploitConfig, exploit
from tactile_rl.trainers.exploration import exploration_spec
from tactile_rl.trainers.options.figures import env_reward_arguments as add_arguments
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.units import UnitStore, progress_printer, run_units

AGENTS = {"skills": "primitives+explorer+inskills", "primitives": "primitives",
          "primitives+explorer": "primitives+explorer"}
"""Each agent and its exSkill's action set."""
WINDOWS = (10, 30)
"""The reward is averaged over the first 10 episodes and over the first 30 (all of them)."""


def env_config(name: str) -> tuple[str, dict[str, Any]]:
    """An ``--envs`` entry ``ID[,KEY=VALUE...]`` as its id and options."""
    from tactile_rl.envs.gym.config import parse_env_option

    env_id, *options = name.split(",")
    return env_id, dict(parse_env_option(option) for option in options)


def skill_set(explored: run_loop.Run, config: RunConfig) -> dict[str, Any]:
    """An exploration run held in memory as a skill set for ``exploit`` (its config, the
    agent's and the world's state: a continuous env's state abstraction comes with it)."""
    return {"config": config.to_dict(), "agent": explored.agent.state_dict(),
            "world": explored.world.state_dict()}


def task_rewards(config: RunConfig, seed: int, episodes: int, actions: str, tau_e: int,
                 skills: dict[str, Any] | None) -> list[float]:
    """The env's own task (``exploit --task env-reward``) on ``config``'s env for
    ``episodes`` episodes of ``tau_e`` steps, with ``skills`` (else from scratch) and the
    exSkill's action set ``actions``: the reward of each episode."""
    task = ExploitConfig(task="env-reward", episodes=episodes, seed=seed,
                         skills=None if skills is None else "explored",
                         ex_skill_actions=actions,  # type: ignore[arg-type]
                         env=config.env, gym=config.gym, agent_options={"tau_e": tau_e})
    return [float(r["external_reward"]) for r in exploit(task, None, skills)]


def one_job(job: tuple[str, int, int, int, int, int]) -> dict[str, Any]:
    """One env and seed: explore, then the env's task with each agent; the per-episode
    rewards."""
    name, seed, explore_episodes, episodes, k, tau_e = job
    env_id, options = env_config(name)
    gym = GymConfig(id=env_id, options=options)
    agent = AgentConfig(k=k, tau_e=tau_e)
    config = RunConfig(env=f"gym:{env_id}", episodes=explore_episodes, seed=seed,
                       checkpoint_every=explore_episodes, agent=agent, gym=gym)
    explored = run_loop.run(exploration_spec(config))
    skills = skill_set(explored, config)
    rewards = {label: task_rewards(config, seed, episodes, actions, tau_e,
                                   skills if label == "skills" else None)
               for label, actions in AGENTS.items()}
    return {"env": name, "seed": seed, "states_covered": int(explored.rows[-1]["states_covered"]),
            "n_states": explored.agent.n_states, "rewards": rewards}


def interval(values: list[float]) -> tuple[float, float]:
    """The mean and the half-width of its 95% interval (Student's t over the values)."""
    from scipy.stats import t

    mean = statistics.fmean(values)
    if len(values) < 2:
        return mean, math.nan
    half = float(t.ppf(0.975, len(values) - 1)) * statistics.stdev(values) / math.sqrt(len(values))
    return mean, half


def summarise(runs: list[dict[str, Any]], episodes: int) -> dict[str, Any]:
    """Per agent: the mean reward per episode over each window, with its interval."""
    table: dict[str, Any] = {}
    for label in AGENTS:
        table[label] = {}
        for window in [w for w in WINDOWS if w <= episodes] or [episodes]:
            per_seed = [statistics.fmean(r["rewards"][label][:window]) for r in runs]
            mean, half = interval(per_seed)
            table[label][f"first_{window}"] = {"mean": mean, "ci95": half}
    return table


def markdown(results: dict[str, Any]) -> str:
    """The table: one row per env and agent, one column per window."""
    windows = sorted({key for env in results.values() for agent in env["summary"].values()
                      for key in agent}, key=lambda key: int(key.split("_")[1]))
    lines = ["| env | agent | " + " | ".join(f"reward/episode, episodes 1-{w.split('_')[1]}"
                                            for w in windows) + " |",
             "|---|---|" + "---|" * len(windows)]
    for name, env in results.items():
        for label, figures in env["summary"].items():
            cells = [f"{figures[w]['mean']:.3f} ± {figures[w]['ci95']:.3f}" for w in windows]
            lines.append(f"| {name} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def draw(results: dict[str, Any], path: Any) -> None:
    """Reward per episode (mean over seeds, 95% band) per env, one line per agent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from tactile_rl.atomic import atomic_path

    fig, axes = plt.subplots(1, len(results), figsize=(4.5 * len(results), 3.4), squeeze=False)
    for axis, (name, env) in zip(axes[0], results.items(), strict=True):
        for label in AGENTS:
            curves = np.array([r["rewards"][label] for r in env["runs"]])
            mean = curves.mean(axis=0)
            x = np.arange(1, len(mean) + 1)
            axis.plot(x, mean, label=label)
            if len(curves) > 1:
                half = [interval(list(column))[1] for column in curves.T]
                axis.fill_between(x, mean - half, mean + half, alpha=0.2)
        axis.set_title(name, fontsize=9)
        axis.set_xlabel("task episode")
        axis.set_ylabel("reward per episode")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    envs, seeds = list(args.envs), args.seeds
    explore_episodes, episodes = args.explore_episodes, args.episodes
    if args.quick:
        envs, seeds, explore_episodes, episodes = envs[:1], 2, 3, 3
    jobs = [(f"{name.replace(',', '_').replace('=', '-')}-seed{seed}",
             (name, seed, explore_episodes, episodes, args.inskills, args.tau_e))
            for name in envs for seed in range(seeds)]
    args.out.mkdir(parents=True, exist_ok=True)
    store = UnitStore(args.out / "env-reward.units",
                      {"explore_episodes": explore_episodes, "episodes": episodes,
                       "inskills": args.inskills, "tau_e": args.tau_e}, args.resume)
    measured = run_units(one_job, jobs, executor_from_args(args), store,
                         progress_printer("env-reward"))
    results: dict[str, Any] = {}
    for name in envs:
        runs = [measured[key] for key, job in jobs if job[0] == name]
        results[name] = {"summary": summarise(runs, episodes), "runs": runs}
    path = args.out / "env-reward.json"
    from tactile_rl.atomic import write_text_atomically

    write_text_atomically(path, json.dumps({"settings": {
        "seeds": seeds, "explore_episodes": explore_episodes, "episodes": episodes,
        "inskills": args.inskills, "tau_e": args.tau_e}, "envs": results}, indent=1) + "\n")
    draw(results, args.out / "env-reward.png")
    print(markdown(results))
    print(f"wrote {path} and {args.out / 'env-reward.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
