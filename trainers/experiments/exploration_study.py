"""How well does curiosity explore? Coverage and skill payoff against standard baselines.

Agents (every one the project's agent, model and solver; only the modules and the explorer's
reward differ, :mod:`tactile_rl.agent.problems`):

- ``curious-k4`` and ``curious-k<K>``: the curious agent, k inSkills, the explorer and the
  progressor (paper section 2.1);
- ``explorer-only``: k = 0, the explorer's novelty reward exp(-c(s')) (the paper's baseline,
  section 3.1.3);
- ``count-bonus``: k = 0, a textbook count-based model-based explorer, the reward
  beta / sqrt(n(s, a)) of MBIE-EB on the same model, an untried primitive worth
  beta / (1 - gamma) (``explorer_reward = count-bonus``);
- ``random``: k = 0, no explorer reward and epsilon 0, so every Q ties and each primitive is
  drawn uniformly (``explorer_reward = none``).

Each (env, agent, seed) explores for the env's episodes through the one run loop
(:mod:`tactile_rl.trainers.run_loop`), in memory. Coverage: ``states_covered`` after every
episode (the distinct RL states visited so far) against primitive steps; as measures, the
episode by which a seed covered every state that any run of the study reached on the env
(the reachable states, as far as the study found them), and the area under the coverage
curve (the mean over episodes of the covered fraction of those states; 1 is everything at
once). Skill payoff, on the envs with a goal of their own (the gym envs): the env's task
(``exploit --task env-reward``) for ``--task-episodes`` episodes with each explored agent's
skill set (the curious agents' exSkill may call primitives, explorer and inSkills; the
explorer-only and count-bonus agents' primitives and their explorer; the random agent's
primitives, its model carried over), and from scratch (primitives; primitives and a fresh
explorer). 95% intervals over the seeds are Student's t.

Writes ``exploration-study.json``, ``exploration-study-coverage.png``,
``exploration-study-payoff.png`` and the tables as ``exploration-study-tables.md``.

Run: ``tactile-rl reproduce exploration-study [--seeds 10] [--quick] [--resume] [--ray]``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from dataclasses import dataclass
from typing import Any

from tactile_rl.agent import AgentConfig
from tactile_rl.envs.chain_walk_config import ChainWalkConfig
from tactile_rl.envs.gym.config import GymConfig
from tactile_rl.trainers import run_loop
from tactile_rl.trainers.executors import executor_from_args
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.env_reward_study import interval, skill_set, task_rewards
from tactile_rl.trainers.exploration import exploration_spec
from tactile_rl.trainers.options.figures import STUDY_ENVS, STUDY_QUICK_ENVS
from tactile_rl.trainers.options.figures import exploration_study_arguments as add_arguments
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.units import UnitStore, progress_printer, run_units

SCRATCH = {"scratch: primitives": "primitives",
           "scratch: primitives+explorer": "primitives+explorer"}
"""The task from scratch: each label's exSkill action set."""
WINDOWS = (10, 30)
"""The task's reward is averaged over its first 10 and first 30 episodes."""
QUICK = {"seeds": 2, "explore_episodes": 4, "task_episodes": 10, "task_tau_e": 25}


@dataclass(frozen=True)
class StudyEnv:
    """One env of the study: its run configuration's env fields and whether it has a task
    of its own (a goal) for ``exploit --task env-reward``."""

    label: str
    fields: dict[str, Any]
    has_goal: bool
    tau_e: int | None = None
    """The episode's primitive steps, if not the agent's default (25; the finger's 20)."""


def study_env(name: str) -> StudyEnv:
    """The env ``name`` of :data:`tactile_rl.trainers.options.figures.STUDY_ENVS`."""
    gym = {"FrozenLake-8x8": ("FrozenLake-v1 8x8",
                              GymConfig(id="FrozenLake-v1", options={"map_name": "8x8"})),
           "CliffWalking": ("CliffWalking-v1", GymConfig(id="CliffWalking-v1")),
           "Taxi": ("Taxi-v4", GymConfig(id="Taxi-v4")),
           "MountainCar-16": ("MountainCar-v0, 16 k-means states",
                              GymConfig(id="MountainCar-v0", abstract_states=16))}
    if name in gym:
        label, config = gym[name]
        return StudyEnv(label, {"env": f"gym:{config.id}", "gym": config}, True)
    if name == "chain-walk-20":
        return StudyEnv("chain walk, 20 states", {"env": "chain-walk"}, False)
    if name == "chain-walk-30-reverse":
        chain = ChainWalkConfig(n_states=30, p_reverse=0.15, goal_states=tuple(range(25, 30)))
        # 50-step episodes: from state 0 the far end is 29 net moves away, out of reach in
        # the paper's 25 steps (a primitive moves on with p = 0.75 and back with p = 0.15)
        return StudyEnv("chain walk, 30 states, 15% reverse moves",
                        {"env": "chain-walk", "chain_walk": chain}, False, tau_e=50)
    if name == "finger":
        return StudyEnv("simulated finger", {"env": "finger-sim"}, False)
    raise ValueError(f"unknown study env {name!r}; expected one of {', '.join(STUDY_ENVS)}")


def agents(large_k: int, count_bonus: float) -> dict[str, tuple[dict[str, Any], str]]:
    """Each agent's ``AgentConfig`` fields and the exSkill action set its skills are used
    with on the task."""
    return {"curious-k4": ({"k": 4}, "primitives+explorer+inskills"),
            f"curious-k{large_k}": ({"k": large_k}, "primitives+explorer+inskills"),
            "explorer-only": ({"k": 0}, "primitives+explorer"),
            "count-bonus": ({"k": 0, "explorer_reward": "count-bonus",
                             "count_bonus": count_bonus}, "primitives+explorer"),
            "random": ({"k": 0, "explorer_reward": "none", "epsilon": 0.0}, "primitives")}


def run_config(name: str, agent: dict[str, Any], seed: int, episodes: int) -> RunConfig:
    """The exploration run of one env, agent and seed (the finger with Table 1's finger
    column)."""
    env = study_env(name)
    if env.tau_e is not None:
        agent = {**agent, "tau_e": env.tau_e}
    config = AgentConfig.finger(**agent) if name == "finger" else AgentConfig(**agent)
    return RunConfig(episodes=episodes, seed=seed, checkpoint_every=episodes, agent=config,
                     **env.fields)


def explore_job(job: tuple[str, dict[str, Any], str, int, int, int, int]) -> dict[str, Any]:
    """One env, agent and seed: the coverage after each episode, the states covered, and
    (on an env with a goal) the task's reward per episode with this agent's skill set."""
    name, agent, actions, seed, episodes, task_episodes, task_tau_e = job
    config = run_config(name, agent, seed, episodes)
    explored = run_loop.run(exploration_spec(config))
    result: dict[str, Any] = {
        "covered": [int(row["states_covered"]) for row in explored.rows],
        "states": [int(s) for s in explored.covered[0].nonzero()[0]],
        "n_states": int(explored.agent.n_states), "tau_e": int(config.agent.tau_e),
        "rewards": None}
    if study_env(name).has_goal:
        result["rewards"] = task_rewards(config, seed, task_episodes, actions, task_tau_e,
                                         skill_set(explored, config))
    return result


def scratch_job(job: tuple[str, int, int, int]) -> dict[str, Any]:
    """One env with a goal and seed: the task from scratch with each action set."""
    name, seed, task_episodes, task_tau_e = job
    config = run_config(name, {"k": 0}, seed, 1)
    return {label: task_rewards(config, seed, task_episodes, actions, task_tau_e, None)
            for label, actions in SCRATCH.items()}


def one_job(job: tuple[Any, ...]) -> dict[str, Any]:
    """A unit: ``("explore", ...)`` or ``("scratch", ...)``."""
    return explore_job(job[1:]) if job[0] == "explore" else scratch_job(job[1:])


def mean_interval(values: list[float]) -> dict[str, float]:
    mean, half = interval(values)
    return {"mean": mean, "ci95": half}


def coverage_summary(runs: list[dict[str, Any]], reachable: int) -> dict[str, Any]:
    """One agent's coverage on one env over its seeds: the curve (mean and 95% half-width
    per episode), the episodes to cover the reachable states, the area under the curve."""
    curves = [run["covered"] for run in runs]
    columns = list(zip(*curves, strict=True))
    curve = [interval([float(v) for v in column]) for column in columns]
    full = [next((e + 1 for e, c in enumerate(covered) if c >= reachable), None)
            for covered in curves]
    reached = [e for e in full if e is not None]
    auc = [statistics.fmean(c / reachable for c in covered) for covered in curves]
    return {"mean": [round(m, 3) for m, _ in curve], "ci95": [round(h, 3) for _, h in curve],
            "final": mean_interval([float(c[-1]) for c in curves]),
            "episodes_to_full": full, "seeds_full": len(reached),
            "episodes_to_full_mean": statistics.fmean(reached) if reached else None,
            "episodes_to_full_median": statistics.median(reached) if reached else None,
            "auc": mean_interval(auc)}


def payoff_summary(per_seed: list[list[float]], episodes: int) -> dict[str, Any]:
    """The task's mean reward per episode over each window, with its interval."""
    return {f"first_{window}": mean_interval([statistics.fmean(r[:window]) for r in per_seed])
            for window in [w for w in WINDOWS if w <= episodes] or [episodes]}


def summarise(name: str, explored: dict[str, list[dict[str, Any]]],
              scratch: list[dict[str, Any]], task_episodes: int) -> dict[str, Any]:
    """One env's tables: coverage per agent, and (with a goal) the payoff per agent."""
    union = sorted({s for runs in explored.values() for run in runs for s in run["states"]})
    first = next(iter(explored.values()))[0]
    env: dict[str, Any] = {
        "label": study_env(name).label, "n_states": first["n_states"], "tau_e": first["tau_e"],
        "reachable": len(union),
        "coverage": {label: coverage_summary(runs, len(union))
                     for label, runs in explored.items()}}
    if scratch:
        rewards = {label: [run["rewards"] for run in runs] for label, runs in explored.items()}
        rewards.update({label: [run[label] for run in scratch] for label in SCRATCH})
        env["payoff"] = {label: payoff_summary(per_seed, task_episodes)
                         for label, per_seed in rewards.items()}
        env["payoff_curves"] = {label: [statistics.fmean(column) for column in
                                        zip(*per_seed, strict=True)]
                                for label, per_seed in rewards.items()}
    return env


def _cell(figure: dict[str, float], digits: int) -> str:
    half = figure["ci95"]
    return f"{figure['mean']:.{digits}f} ± " + ("n/a" if math.isnan(half) else
                                                 f"{half:.{digits}f}")


def markdown(results: dict[str, Any], seeds: int) -> str:
    """The tables: coverage (final states, episodes to full coverage, area under the curve)
    and skill payoff."""
    lines = [f"### Coverage ({seeds} seeds per agent and env; mean ± 95% half-width)", "",
             "| env | agent | states covered (of reachable) | seeds that covered all | "
             "episodes to cover all (median) | area under the coverage curve |",
             "|---|---|---|---|---|---|"]
    for env in results.values():
        for row, (label, cov) in enumerate(env["coverage"].items()):
            median = cov["episodes_to_full_median"]
            name = "" if row else (f"{env['label']} ({env['reachable']} of {env['n_states']} "
                                   f"states reached, {len(cov['mean'])} episodes of "
                                   f"{env['tau_e']} steps)")
            lines.append(f"| {name} | {label} | "
                         f"{_cell(cov['final'], 1)} | {cov['seeds_full']}/{seeds} | "
                         f"{'-' if median is None else f'{median:g}'} | "
                         f"{_cell(cov['auc'], 3)} |")
    payoff = {name: env for name, env in results.items() if "payoff" in env}
    if payoff:
        windows = sorted({w for env in payoff.values() for agent in env["payoff"].values()
                          for w in agent}, key=lambda w: int(w.split("_")[1]))
        lines += ["", f"### Skill payoff: the env's own task (mean reward per task episode; "
                      f"{seeds} seeds)", "",
                  "| env | agent | " + " | ".join(f"episodes 1-{w.split('_')[1]}"
                                                 for w in windows) + " |",
                  "|---|---|" + "---|" * len(windows)]
        for env in payoff.values():
            small = all(abs(f["mean"]) < 10 for agent in env["payoff"].values()
                        for f in agent.values())
            for row, (label, figures) in enumerate(env["payoff"].items()):
                cells = [_cell(figures[w], 3 if small else 1) for w in windows if w in figures]
                lines.append(f"| {'' if row else env['label']} | {label} | "
                             + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _save(fig: Any, path: Any) -> None:
    from tactile_rl.atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)


def draw_coverage(results: dict[str, Any], path: Any) -> None:
    """States covered (of the reachable) against primitive steps, mean and 95% band, one
    panel per env and one line per agent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    columns = min(4, len(results))
    rows = math.ceil(len(results) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.3 * rows), squeeze=False)
    for axis, env in zip(axes.flat, results.values(), strict=False):
        for label, cov in env["coverage"].items():
            mean, half = np.array(cov["mean"]), np.nan_to_num(np.array(cov["ci95"]))
            steps = np.arange(1, len(mean) + 1) * env["tau_e"]
            axis.plot(steps, mean, label=label, linewidth=1.2)
            axis.fill_between(steps, mean - half, mean + half, alpha=0.2)
        axis.axhline(env["reachable"], color="grey", linewidth=0.6, linestyle=":")
        axis.set_title(env["label"], fontsize=9)
        axis.set_xlabel("primitive steps", fontsize=8)
        axis.set_ylabel("states covered", fontsize=8)
    for axis in list(axes.flat)[len(results):]:
        axis.axis("off")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def draw_payoff(results: dict[str, Any], path: Any) -> None:
    """The task's reward per episode (mean over seeds), one panel per env with a goal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = [env for env in results.values() if "payoff_curves" in env]
    if not envs:
        return
    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.3), squeeze=False)
    for axis, env in zip(axes[0], envs, strict=True):
        for label, curve in env["payoff_curves"].items():
            axis.plot(range(1, len(curve) + 1), curve, label=label, linewidth=1.1,
                      linestyle="--" if label.startswith("scratch") else "-")
        axis.set_title(env["label"], fontsize=9)
        axis.set_xlabel("task episode", fontsize=8)
        axis.set_ylabel("reward per episode", fontsize=8)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    names, seeds = list(args.envs), args.seeds
    task_episodes, task_tau_e = args.task_episodes, args.task_tau_e
    episodes = {name: max(1, round(STUDY_ENVS[name] * args.episodes_scale)) for name in names}
    if args.quick:
        names = [name for name in names if name in STUDY_QUICK_ENVS] or names[:1]
        seeds, task_episodes, task_tau_e = QUICK["seeds"], QUICK["task_episodes"], \
            QUICK["task_tau_e"]
        episodes = {name: QUICK["explore_episodes"] for name in names}
    study_agents = agents(args.large_k, args.count_bonus)
    jobs: list[tuple[str, tuple[Any, ...]]] = []
    for name in names:
        for label, (agent, actions) in study_agents.items():
            jobs += [(f"{name}-{label}-seed{seed}",
                      ("explore", name, agent, actions, seed, episodes[name], task_episodes,
                       task_tau_e)) for seed in range(seeds)]
        if study_env(name).has_goal:
            jobs += [(f"{name}-scratch-seed{seed}", ("scratch", name, seed, task_episodes,
                                                     task_tau_e)) for seed in range(seeds)]
    settings = {"envs": names, "seeds": seeds, "episodes": episodes, "large_k": args.large_k,
                "count_bonus": args.count_bonus, "task_episodes": task_episodes,
                "task_tau_e": task_tau_e}
    args.out.mkdir(parents=True, exist_ok=True)
    store = UnitStore(args.out / "exploration-study.units", settings, args.resume)
    start = time.perf_counter()
    measured = run_units(one_job, jobs, executor_from_args(args), store,
                         progress_printer("exploration-study"))
    results: dict[str, Any] = {}
    for name in names:
        explored = {label: [measured[f"{name}-{label}-seed{seed}"] for seed in range(seeds)]
                    for label in study_agents}
        scratch = [measured[f"{name}-scratch-seed{seed}"] for seed in range(seeds)] \
            if study_env(name).has_goal else []
        results[name] = summarise(name, explored, scratch, task_episodes)
    from tactile_rl.atomic import write_text_atomically

    path = args.out / "exploration-study.json"
    units = {key: {name: value for name, value in unit.items() if name != "states"}
             for key, unit in measured.items()}  # the covered states stay in the units folder
    write_text_atomically(path, json.dumps(
        {"settings": settings, "seconds_this_run": round(time.perf_counter() - start, 1),
         "envs": results, "units": units}, separators=(",", ":")) + "\n")
    draw_coverage(results, args.out / "exploration-study-coverage.png")
    draw_payoff(results, args.out / "exploration-study-payoff.png")
    tables = markdown(results, seeds)
    write_text_atomically(args.out / "exploration-study-tables.md", tables)
    print(tables)
    print(f"wrote {path}, exploration-study-coverage.png, exploration-study-payoff.png and "
          f"exploration-study-tables.md in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
