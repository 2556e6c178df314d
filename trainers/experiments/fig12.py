"""``tactile-rl reproduce fig12``: surface classification with and without saved skills (Fig. 12).

Four agents learn the classification task (``exploit --task classify-surface``, section
3.2.3; :mod:`tactile_rl.envs.finger_task`) on each of the five surfaces, 30 episodes of 20
primitives,
10 repeats each (``--repeats``):

- ``saved skills``: the skill set ``finger-<surface>.pt`` of ``--skills-dir`` (an exploration
  checkpoint of ``explore --env finger-sim --surface S --inskills 5``; the released ones are
  made by ``tactile-rl reproduce pretrained``); the exSkill may use the primitives, the
  explorer and the inSkills, and the inSkills keep learning with the external reward added
  to those on the call stack when it came;
- ``untrained inSkills``: the paper's baseline, "a learning agent without such
  previously-learned skills": the same agent with as many inSkills (k = 5) untrained, that is
  ``exploit --inskills 5`` without ``--skills``, with the same action set;
- ``primitives only`` and ``primitives + explorer``: no inSkills (k = 0), the exSkill with
  only the primitives, or with the primitives and the explorer.

Repeat r runs with task seed ``--seed + r`` for every agent (the same finger start positions
where the runs coincide), and every agent on a surface classifies against the same seven
references (recorded with the skill set's calibration repetitions and seed; the slides made by
the finger's own primitives, or with ``--slide-references scripted`` the scripted ramp). The
measure is the external reward per episode (correct classifications; each one repositions the
finger), averaged over repeats and surfaces; the JSON gives it per surface and per repeat, the
means (and s.e.m. over runs) over episodes 1-10 and over all episodes and in the windows 1-5,
6-10, 11-20 and 21-30, the mean per-episode slope of each run's reward (does it rise during
the task?), and the saved-skill agent's ratios over episodes 1-10 and over all episodes to
each other agent. Per-surface numbers are marked as claims only with 10 or more repeats. It
also records, per run, the modules the exSkill called and the class (of the seven references)
nearest each inSkill's cluster centre before and after the task.

``--agents`` runs a subset of the four (e.g. ``saved-skills untrained`` for a variant).
Each finished run is kept at once in ``<out>/<name>.units/``
(:class:`tactile_rl.trainers.units.UnitStore`); ``--resume`` reuses the runs there if the settings
match
and runs only the rest. The runs go to ``--workers`` local processes or, with ``--ray
[ADDRESS]``, to Ray (:mod:`tactile_rl.trainers.executors`).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from tactile_rl.agent import EpisodeResult
from tactile_rl.envs.finger.surface_names import surface_name
from tactile_rl.envs.finger.surfaces import SURFACES
from tactile_rl.envs.finger_task import (
    CLASSES,
    nearest_class,
    scripted_recordings,
    slide_recordings,
)
from tactile_rl.trainers import run_loop
from tactile_rl.trainers.checkpoint import file_sha256, load_checkpoint
from tactile_rl.trainers.executors import LocalExecutor, executor_from_args
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.exploitation import ExploitConfig, exploitation_spec
from tactile_rl.trainers.exploration import module_name
from tactile_rl.trainers.options.figures import FIG12_AGENT_OPTIONS as AGENT_OPTIONS
from tactile_rl.trainers.options.figures import (
    FIG12_MIN_REPEATS_PER_SURFACE as MIN_REPEATS_PER_SURFACE,
)
from tactile_rl.trainers.options.figures import FIG12_UNTRAINED as UNTRAINED
from tactile_rl.trainers.options.figures import FIG12_WITH_SKILLS as WITH_SKILLS
from tactile_rl.trainers.options.figures import fig12_arguments as add_arguments
from tactile_rl.trainers.run_loop import Callback, Run
from tactile_rl.trainers.tasks import task_of
from tactile_rl.trainers.units import UnitStore, run_units

AGENTS: dict[str, tuple[str, str]] = {
    WITH_SKILLS: ("saved", "primitives+explorer+inskills"),
    UNTRAINED: ("untrained", "primitives+explorer+inskills"),
    "primitives only": ("none", "primitives"),
    "primitives + explorer": ("none", "primitives+explorer"),
}
"""agent -> (its inSkills: the saved skill set's, as many untrained, or none; the exSkill's
action set)."""
FIRST = 10
"""The first measure: the mean reward over episodes 1-10."""
WINDOWS = ((1, 5), (6, 10), (11, 20), (21, 30))
"""Episode windows (1-based, inclusive) for whether the reward rises during the task."""


@dataclass(frozen=True)
class Job:
    """One repeat of one agent on one surface."""

    agent: str
    surface: str
    repeat: int
    seed: int
    episodes: int
    skills: str | None
    """The saved skill set (also for the untrained agent: its k and calibration)."""
    cache: str | None
    repetitions: int
    epsilon: float
    slide_references: str
    epsilon_actions: str = "all"
    """What an epsilon draw picks from (``AgentConfig.epsilon_actions``)."""


def output_name(slide_references: str, epsilon_actions: str = "all") -> str:
    """The stem of the PNG, JSON and runs file of one variant of the experiment."""
    name = "fig12" if slide_references == "primitive" else f"fig12-{slide_references}-slides"
    return name if epsilon_actions == "all" else f"{name}-epsilon-{epsilon_actions}"


def skill_path(skills_dir: Path, surface: str) -> Path:
    """The skill set of ``surface`` in ``skills_dir``; a clear error if it is not there."""
    path = skills_dir / f"finger-{surface.replace('_', '-')}.pt"
    if not path.is_file():
        raise FileNotFoundError(
            f"no skill set {path}: make the released ones with `tactile-rl reproduce "
            f"pretrained`, or pass --skills-dir with finger-<surface>.pt exploration "
            f"checkpoints (`tactile-rl explore --env finger-sim --surface S --inskills 5`, "
            f"then copy its last.pt)")
    return path


def one_run(job: Job) -> dict[str, Any]:
    """One repeat of one agent on one surface: per-episode reward and what it used."""
    inskills, actions = AGENTS[job.agent]
    checkpoint = None if job.skills is None else load_checkpoint(job.skills)
    k = 0
    if inskills == "untrained":
        assert checkpoint is not None
        k = task_of("classify-surface").saved_run(checkpoint).agent.k
    config = ExploitConfig(task="classify-surface", episodes=job.episodes,
                           seed=job.seed + job.repeat,
                           skills=job.skills if inskills == "saved" else None, inskills=k,
                           ex_skill_actions=actions,  # type: ignore[arg-type]
                           ex_skill_epsilon=job.epsilon, surface=job.surface,
                           reference_repetitions=job.repetitions,
                           slide_references=job.slide_references,
                           epsilon_actions=job.epsilon_actions)
    spec = exploitation_spec(config, checkpoint if inskills == "saved" else None,
                             None if job.cache is None else Path(job.cache))
    usage = SkillUsage()
    rows = run_loop.run(spec, None, callbacks=[usage]).rows
    return {"agent": job.agent, "surface": job.surface, "repeat": job.repeat,
            "rewards": [float(r["external_reward"]) for r in rows],
            "ex_skill_calls": dict(sorted(usage.calls.items())),
            "inskill_classes_before": usage.before, "inskill_classes_after": usage.after}


class SkillUsage(Callback):
    """What the exSkill called, and the classes nearest the inSkills' cluster centres before
    and after the task."""

    def __init__(self) -> None:
        self.calls = Counter[str]()
        self.before: list[str] = []
        self.after: list[str] = []

    @staticmethod
    def centre_classes(run: Run) -> list[str]:
        agent = run.agent
        if agent.abstractor is None:
            return []
        references = run.world.class_references  # type: ignore[attr-defined]
        return [CLASSES[int(c)] for c in nearest_class(agent.abstractor.centres(), references)]

    def on_start(self, run: Run) -> None:
        self.before = self.centre_classes(run)

    def on_episode(self, run: Run, result: EpisodeResult, row: dict[str, Any]) -> None:
        agent = run.agent
        self.calls.update(module_name(agent, called)
                          for caller, called, _, _ in result.record.agent(0).calls
                          if caller == agent.layout.ex_skill(0))

    def on_end(self, run: Run) -> None:
        self.after = self.centre_classes(run)


def mean(values: list[float]) -> float:
    return float(statistics.fmean(values)) if values else 0.0


def sem(values: list[float]) -> float:
    """Standard error of the mean (0 for fewer than two values)."""
    return statistics.stdev(values) / len(values) ** 0.5 if len(values) > 1 else 0.0


def slope(rewards: list[float]) -> float:
    """The least-squares slope of one run's reward against its episode number."""
    n = len(rewards)
    if n < 2:
        return 0.0
    centre = (n - 1) / 2
    return (sum((e - centre) * r for e, r in enumerate(rewards))
            / sum((e - centre) ** 2 for e in range(n)))


def windows_of(episodes: int) -> list[tuple[int, int]]:
    """``WINDOWS`` clipped to the run's length (empty windows dropped)."""
    return [(a, min(b, episodes)) for a, b in WINDOWS if a <= episodes]


def _measures(repeats: list[list[float]], episodes: int) -> dict[str, Any]:
    """Means and s.e.m. over runs of one group of runs (each a list of per-episode rewards)."""
    first = min(FIRST, episodes)
    out: dict[str, Any] = {"runs": len(repeats),
                           "mean": [mean([r[e] for r in repeats]) for e in range(episodes)]}
    spans = [(1, first), (1, episodes), *windows_of(episodes)]
    for a, b in spans:
        per_run = [mean(r[a - 1:b]) for r in repeats]
        out[f"mean_{a}_{b}"] = mean(per_run)
        out[f"sem_{a}_{b}"] = sem(per_run)
    slopes = [slope(r) for r in repeats]
    out["slope_per_episode"] = mean(slopes)
    out["slope_sem"] = sem(slopes)
    return out


def summarise(runs: list[dict[str, Any]], surfaces: list[str], episodes: int
              ) -> dict[str, Any]:
    """Per agent and per surface: the measures of ``_measures``; then the saved-skill
    agent's ratios over episodes 1-10 and over all episodes. Runs are weighted alike, so with
    as many repeats per surface the overall mean is the mean of the surfaces' means."""
    first = min(FIRST, episodes)
    agents: dict[str, Any] = {}
    for name in AGENTS:
        mine = [r for r in runs if r["agent"] == name]
        if not mine:
            continue
        per_surface: dict[str, dict[str, Any]] = {}
        for surface in surfaces:
            repeats = [r["rewards"] for r in mine if r["surface"] == surface]
            per_surface[surface] = {**_measures(repeats, episodes), "repeats": repeats}
        agents[name] = {**_measures([r["rewards"] for r in mine], episodes),
                        "per_surface": per_surface}
    ratios: dict[str, Any] = {}
    if WITH_SKILLS in agents:
        skilled = agents[WITH_SKILLS]
        for name, summary in agents.items():
            if name == WITH_SKILLS:
                continue
            ratios[name] = {
                span: {"overall": _ratio(skilled[key], summary[key]),
                       "per_surface": {s: _ratio(skilled["per_surface"][s][key],
                                                 summary["per_surface"][s][key])
                                       for s in surfaces}}
                for span, key in ((f"1_{first}", f"mean_1_{first}"),
                                  (f"1_{episodes}", f"mean_1_{episodes}"))}
    least = min((len(s["repeats"]) for a in agents.values()
                 for s in a["per_surface"].values()), default=0)
    return {"agents": agents, "ratios_saved_skills_over": ratios,
            "per_surface_claims": least >= MIN_REPEATS_PER_SURFACE}


def _ratio(a: float, b: float) -> float | None:
    return a / b if b > 0 else None


def unit_key(job: Job) -> str:
    """The file name of one run in the experiment's unit store."""
    return f"{job.agent.replace(' ', '-')}-{job.surface}-r{job.repeat}"


def run(args: argparse.Namespace) -> int:
    # small solves and windows: threads only contend (docs/design.md#threads)
    torch.set_num_threads(1)
    repeats, episodes = (1, 3) if args.quick else (args.repeats, args.episodes)
    workers = 1 if args.quick else args.workers
    executor = executor_from_args(args) if args.ray else LocalExecutor(workers)
    if repeats < 1 or episodes < 1:
        raise ValueError(f"--repeats and --episodes must be >= 1, got {repeats}, {episodes}")
    if not 0.0 <= args.task_epsilon <= 1.0:
        raise ValueError(f"--task-epsilon must be in [0, 1], got {args.task_epsilon}")
    surfaces = [surface_name(s) for s in (args.surfaces or list(SURFACES))]
    skills: dict[str, dict[str, Any]] = {}
    for surface in surfaces:
        path = skill_path(args.skills_dir, surface)
        saved = task_of("classify-surface").saved_run(load_checkpoint(path))
        if saved.finger.surface != surface:
            raise ValueError(f"{path} was learned on {saved.finger.surface}, not {surface}")
        skills[surface] = {"path": str(path), "sha256": file_sha256(path),
                           "exploration_episodes": saved.episodes,
                           "seed": saved.seed, "k": saved.agent.k,
                           "calibration_repetitions": saved.finger.calibration_repetitions}
    cache = None if args.no_cache else args.cache
    if cache is not None:  # record the references once, before the workers load them
        for n in sorted({s["calibration_repetitions"] for s in skills.values()}):
            scripted_recordings(n, 0, cache)
            slide_recordings(n, 0, cache)
    chosen = [AGENT_OPTIONS[a] for a in args.agents] if args.agents else list(AGENTS)
    chosen = [name for name in AGENTS if name in chosen]  # the table's order
    # Every agent on a surface classifies against the same references: those of the skill
    # set's calibration (the released sets: 20 repetitions, the finger's default).
    # Absolute paths: a Ray worker's current folder is not this one.
    jobs = [Job(name, surface, r, args.seed, episodes, str(Path(skills[surface]["path"]).resolve()),
                None if cache is None else str(cache.resolve()),
                skills[surface]["calibration_repetitions"], args.task_epsilon,
                args.slide_references, args.epsilon_actions)
            for r in range(repeats) for surface in surfaces for name in chosen]
    # Repeat-major: the runs finished at any time are whole repeats of every agent and surface
    # (a run stopped early and resumed with fewer --repeats still compares like with like).
    name = output_name(args.slide_references, args.epsilon_actions)
    settings = {"seed": args.seed, "episodes": episodes, "task_epsilon": args.task_epsilon,
                "slide_references": args.slide_references,
                "epsilon_actions": args.epsilon_actions,
                # The skill sets by content: regenerated ones are other settings, a moved
                # folder is not.
                "skills": {surface: {key: value for key, value in entry.items() if key != "path"}
                           for surface, entry in skills.items()}}
    store = UnitStore(args.out / f"{name}.units", settings, args.resume)
    units = [(unit_key(job), job) for job in jobs]
    resumed = sum(store.has(key) for key, _ in units)
    start = time.perf_counter()

    def report_run(key: str, result: dict[str, Any], count: int, to_run: int) -> None:
        print(f"fig12: {count}/{to_run} {result['agent']}, {result['surface']}, repeat "
              f"{result['repeat']}: {sum(result['rewards']):.0f} correct "
              f"({time.perf_counter() - start:.0f} s)", flush=True)

    by_key = run_units(one_run, units, executor, store, report_run)
    seconds = time.perf_counter() - start
    runs = sorted(by_key.values(),
                  key=lambda r: (list(AGENTS).index(r["agent"]), surfaces.index(r["surface"]),
                                 r["repeat"]))
    data = {"episodes": episodes, "repeats": repeats, "surfaces": surfaces,
            "steps_per_episode": 20, "task_epsilon": args.task_epsilon, "seed": args.seed,
            "slide_references": args.slide_references,
            "epsilon_actions": args.epsilon_actions, "classes": list(CLASSES),
            "skills": skills, "wall_time_s": seconds, "runs_resumed": resumed,
            "workers": workers, **summarise(runs, surfaces, episodes), "runs": runs}
    (args.out / f"{name}.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / f"{name}.png")
    report(data)
    print(f"fig12: {len(units) - resumed} runs in {seconds:.1f} s; wrote "
          f"{args.out / (name + '.png')}")
    return 0


def report(data: dict[str, Any]) -> None:
    """Print the overall means, windows, ratios and (with enough repeats) the surfaces."""
    episodes, first = data["episodes"], min(FIRST, data["episodes"])
    spans = windows_of(episodes)
    for name, summary in data["agents"].items():
        windows = " / ".join(f"{summary[f'mean_{a}_{b}']:.2f}" for a, b in spans)
        print(f"fig12: {name:22s} episodes 1-{first}: {summary[f'mean_1_{first}']:.2f} "
              f"+- {summary[f'sem_1_{first}']:.2f}, 1-{episodes}: "
              f"{summary[f'mean_1_{episodes}']:.2f} +- {summary[f'sem_1_{episodes}']:.2f}; "
              f"windows {', '.join(f'{a}-{b}' for a, b in spans)}: {windows}; slope "
              f"{summary['slope_per_episode']:+.3f} +- {summary['slope_sem']:.3f} per episode")
    for name, spans_ratio in data["ratios_saved_skills_over"].items():
        text = ", ".join(f"episodes {span.replace('_', '-')}: "
                         + ("n/a" if r["overall"] is None else f"{r['overall']:.2f}")
                         for span, r in spans_ratio.items())
        print(f"fig12: saved skills / {name}: {text}")
    if not data["per_surface_claims"]:
        print(f"fig12: per surface not reported: fewer than {MIN_REPEATS_PER_SURFACE} repeats "
              f"(in the JSON all the same)")
        return
    for name, summary in data["agents"].items():
        per = " ".join(f"{s}: {v[f'mean_1_{first}']:.2f}"
                       for s, v in summary["per_surface"].items())
        print(f"fig12: {name:22s} per surface, episodes 1-{first}: {per}")


def plot(data: dict[str, Any], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = min(FIRST, data["episodes"])
    fig, (curves, bars) = plt.subplots(1, 2, figsize=(11, 4),
                                       gridspec_kw={"width_ratios": [3, 2]})
    episodes = range(1, data["episodes"] + 1)
    for name, summary in data["agents"].items():
        runs = [rep for s in summary["per_surface"].values() for rep in s["repeats"]]
        band = [sem([r[e] for r in runs]) for e in range(data["episodes"])]
        line, = curves.plot(episodes, summary["mean"], label=name)
        curves.fill_between(episodes, [m - s for m, s in zip(summary["mean"], band, strict=True)],
                            [m + s for m, s in zip(summary["mean"], band, strict=True)],
                            color=line.get_color(), alpha=0.15)
    curves.axvspan(0.5, first + 0.5, color="grey", alpha=0.08)
    curves.set_xlabel("task episode (20 primitives)")
    curves.set_ylabel("reward per episode (correct classifications)")
    curves.set_title(f"{len(data['surfaces'])} surfaces x {data['repeats']} repeats "
                     f"(band: s.e.m. over runs)", fontsize=9)
    curves.legend(fontsize=8)
    width = 0.8 / max(1, len(data["agents"]))
    for i, (name, summary) in enumerate(data["agents"].items()):
        values = [summary["per_surface"][s][f"mean_1_{first}"] for s in data["surfaces"]]
        bars.bar([j + i * width for j in range(len(values))], values, width, label=name)
    bars.set_xticks([j + 0.4 - width / 2 for j in range(len(data["surfaces"]))],
                    [s.replace("_", "\n") for s in data["surfaces"]], fontsize=8)
    bars.set_ylabel(f"mean reward, episodes 1-{first}")
    bars.set_title("per surface", fontsize=9)
    variant = [text for text, on in (
        ("scripted slide references", data.get("slide_references") == "scripted"),
        ("epsilon draws primitives", data.get("epsilon_actions") == "primitives")) if on]
    fig.suptitle("Figure 12: surface classification with and without saved skills"
                 + (f" ({', '.join(variant)})" if variant else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
