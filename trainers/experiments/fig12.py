"""``tactile-rl reproduce fig12``: surface classification with and without saved skills (Fig. 12).

Three agents learn the classification task (``exploit --task classify-surface``, section
3.2.3; :mod:`envs.finger_task`) on each of the five surfaces, 30 episodes of 20 primitives,
3 repeats each:

- ``saved skills``: the skill set ``finger-<surface>.pt`` of ``--skills-dir`` (an exploration
  checkpoint of ``explore --env finger-sim --surface S --inskills 5``; the released ones are
  made by ``tactile-rl reproduce pretrained``); the exSkill may use the primitives, the
  explorer and the inSkills, and the inSkills keep learning with the external reward added
  to those on the call stack when it came;
- ``primitives only`` and ``primitives + explorer``: no inSkills (k = 0), the exSkill with
  only the primitives, or with the primitives and the explorer.

Repeat r runs with task seed ``--seed + r`` for every agent (the same finger start positions
where the runs coincide), and every agent on a surface classifies against the same seven
references (recorded with the skill set's calibration repetitions and seed). The measure is
the external reward per episode (correct classifications; each one repositions the finger),
averaged over repeats and surfaces; the JSON gives it per surface and per repeat, the mean
over episodes 1-10 and over all episodes, and the ratio of the saved-skill agent's episodes
1-10 mean to each other agent's. It also records, per run, the modules the exSkill called and
the class (of the seven references) nearest each inSkill's cluster centre before and after
the task.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import Counter
from pathlib import Path
from typing import Any

import torch

from envs.finger.surfaces import SURFACES
from envs.finger_task import CLASSES, nearest_class, scripted_recordings, slide_recordings
from envs.finger_world import surface_name
from tactile_rl.agent import TASK
from trainers.checkpoint import load_checkpoint
from trainers.experiments import map_jobs, run_as_script
from trainers.exploit import RECORDINGS_CACHE, ExploitConfig, metrics_row, saved_run, task_agent
from trainers.explore import module_name
from trainers.locations import RELEASED_SKILLS

AGENTS: dict[str, tuple[bool, str]] = {
    "saved skills": (True, "primitives+explorer+inskills"),
    "primitives only": (False, "primitives"),
    "primitives + explorer": (False, "primitives+explorer"),
}
"""agent -> (loads the saved skills, the exSkill's action set)."""
WITH_SKILLS = "saved skills"
DEFAULT_SKILLS_DIR = RELEASED_SKILLS
FIRST = 10
"""The measure reported: the mean reward over episodes 1-10."""
Job = tuple[str, str, int, int, int, str | None, str | None, int, float]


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
    name, surface, repeat, seed, episodes, skills, cache, repetitions, epsilon = job
    _, actions = AGENTS[name]
    config = ExploitConfig(task="classify-surface", episodes=episodes, seed=seed + repeat,
                           skills=skills, ex_skill_actions=actions,  # type: ignore[arg-type]
                           ex_skill_epsilon=epsilon, surface=surface,
                           reference_repetitions=repetitions)
    checkpoint = None if skills is None else load_checkpoint(skills)
    agent, world = task_agent(config, checkpoint, None if cache is None else Path(cache))
    references = world.references  # type: ignore[attr-defined]

    def centre_classes() -> list[str]:
        if agent.abstractor is None:
            return []
        centres = agent.abstractor.centres()
        return [CLASSES[int(c)] for c in nearest_class(centres, references)]

    before = centre_classes()
    rows, calls = [], Counter[str]()
    for episode in range(1, episodes + 1):
        record = agent.run_episode(world, mode=TASK).record
        rows.append(metrics_row(episode, agent, world, record))
        calls.update(module_name(agent, called) for caller, called, _, _ in record.agent(0).calls
                     if caller == agent.layout.ex_skill(0))
    return {"agent": name, "surface": surface, "repeat": repeat,
            "rewards": [float(r["external_reward"]) for r in rows],
            "ex_skill_calls": dict(sorted(calls.items())),
            "inskill_classes_before": before, "inskill_classes_after": centre_classes()}


def mean(values: list[float]) -> float:
    return float(statistics.fmean(values)) if values else 0.0


def summarise(runs: list[dict[str, Any]], surfaces: list[str], episodes: int
              ) -> dict[str, Any]:
    """Per agent: mean reward per episode (over repeats and surfaces), per surface, and the
    means over episodes 1-10 and all episodes; then the saved-skill agent's ratios."""
    first = min(FIRST, episodes)
    agents: dict[str, Any] = {}
    for name in AGENTS:
        mine = [r for r in runs if r["agent"] == name]
        if not mine:
            continue
        per_surface: dict[str, dict[str, Any]] = {}
        for surface in surfaces:
            repeats = [r["rewards"] for r in mine if r["surface"] == surface]
            curve = [mean([rep[e] for rep in repeats]) for e in range(episodes)]
            per_surface[surface] = {"mean": curve, "repeats": repeats,
                                    f"mean_1_{first}": mean(curve[:first]),
                                    "mean_all": mean(curve)}
        curve = [mean([per_surface[s]["mean"][e] for s in surfaces]) for e in range(episodes)]
        agents[name] = {"mean": curve, f"mean_1_{first}": mean(curve[:first]),
                        "mean_all": mean(curve), "per_surface": per_surface}
    key = f"mean_1_{first}"
    ratios: dict[str, Any] = {}
    if WITH_SKILLS in agents:
        skilled = agents[WITH_SKILLS]
        for name, summary in agents.items():
            if name == WITH_SKILLS:
                continue
            ratios[name] = {
                "overall": _ratio(skilled[key], summary[key]),
                "per_surface": {s: _ratio(skilled["per_surface"][s][key],
                                          summary["per_surface"][s][key]) for s in surfaces}}
    return {"agents": agents, f"ratio_1_{first}_saved_skills_over": ratios}


def _ratio(a: float, b: float) -> float | None:
    return a / b if b > 0 else None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--skills-dir", type=Path, default=DEFAULT_SKILLS_DIR,
                        help="folder of finger-<surface>.pt skill sets (default: the released "
                             "ones, made by `tactile-rl reproduce pretrained`)")
    parser.add_argument("--surfaces", nargs="+", default=None,
                        help="a subset of the five surfaces (default: all)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=12_000, help="task seed of repeat 0")
    parser.add_argument("--task-epsilon", type=float, default=0.1,
                        help="epsilon of every module in the task (the paper keeps it on)")
    parser.add_argument("--quick", action="store_true",
                        help="1 repeat, 3 episodes, one process (for tests)")
    parser.add_argument("--workers", type=int, default=2, help="processes")
    parser.add_argument("--cache", type=Path, default=RECORDINGS_CACHE,
                        help="folder of cached scripted recordings (the references)")
    parser.add_argument("--no-cache", action="store_true", help="record the references afresh")
    parser.add_argument("--out", type=Path, default=Path("figures"))


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)  # small solves and windows: threads only contend (DESIGN 4)
    repeats, episodes = (1, 3) if args.quick else (args.repeats, args.episodes)
    workers = 1 if args.quick else args.workers
    if repeats < 1 or episodes < 1:
        raise ValueError(f"--repeats and --episodes must be >= 1, got {repeats}, {episodes}")
    if not 0.0 <= args.task_epsilon <= 1.0:
        raise ValueError(f"--task-epsilon must be in [0, 1], got {args.task_epsilon}")
    surfaces = [surface_name(s) for s in (args.surfaces or list(SURFACES))]
    skills: dict[str, dict[str, Any]] = {}
    for surface in surfaces:
        path = skill_path(args.skills_dir, surface)
        saved = saved_run(load_checkpoint(path), "classify-surface")
        if saved.finger.surface != surface:
            raise ValueError(f"{path} was learned on {saved.finger.surface}, not {surface}")
        skills[surface] = {"path": str(path), "exploration_episodes": saved.episodes,
                           "seed": saved.seed, "k": saved.agent.k,
                           "calibration_repetitions": saved.finger.calibration_repetitions}
    cache = None if args.no_cache else args.cache
    if cache is not None:  # record the references once, before the workers load them
        for n in sorted({s["calibration_repetitions"] for s in skills.values()}):
            scripted_recordings(n, 0, cache)
            slide_recordings(n, 0, cache)
    # Every agent on a surface classifies against the same references: those of the skill
    # set's calibration (the released sets: 20 repetitions, the finger's default).
    jobs: list[Job] = [
        (name, surface, r, args.seed, episodes,
         skills[surface]["path"] if with_skills else None,
         None if cache is None else str(cache), skills[surface]["calibration_repetitions"],
         args.task_epsilon)
        for name, (with_skills, _) in AGENTS.items() for surface in surfaces
        for r in range(repeats)]
    start = time.perf_counter()
    runs = map_jobs(one_run, jobs, workers)
    seconds = time.perf_counter() - start
    data = {"episodes": episodes, "repeats": repeats, "surfaces": surfaces,
            "steps_per_episode": 20, "task_epsilon": args.task_epsilon, "seed": args.seed,
            "classes": list(CLASSES), "skills": skills,
            "wall_time_s": seconds, "workers": workers,
            **summarise(runs, surfaces, episodes), "runs": runs}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fig12.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / "fig12.png")
    first = min(FIRST, episodes)
    for name, summary in data["agents"].items():
        per = " ".join(f"{s}: {v[f'mean_1_{first}']:.2f}"
                       for s, v in summary["per_surface"].items())
        print(f"fig12: {name:22s} episodes 1-{first}: {summary[f'mean_1_{first}']:.2f} "
              f"all: {summary['mean_all']:.2f} ({per})")
    print(f"fig12: {len(jobs)} runs in {seconds:.1f} s; wrote {args.out / 'fig12.png'}")
    return 0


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
        sem = [statistics.stdev(r[e] for r in runs) / len(runs) ** 0.5 if len(runs) > 1 else 0.0
               for e in range(data["episodes"])]
        line, = curves.plot(episodes, summary["mean"], label=name)
        curves.fill_between(episodes, [m - s for m, s in zip(summary["mean"], sem, strict=True)],
                            [m + s for m, s in zip(summary["mean"], sem, strict=True)],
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
    fig.suptitle("Figure 12: surface classification with and without saved skills")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
