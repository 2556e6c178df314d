"""The finger study: which skills curious exploration finds on each surface.

For every surface (seed ``--seed``): a finger exploration run of ``--episodes`` episodes
(made, timed, or reused from ``./runs/finger-skills-<surface>-seed<seed>`` when
finished), each inSkill named by its nearest scripted movement class, whether free, tap and
slide each have an inSkill, the stabilisation episode (from which the explorer holds the
majority of the progressor's steps, ``tactile_rl.trainers.stabilisation``) with the other
stabilisation
measures (among them the paper's reward criterion, every inSkill's intrinsic reward below r_x
to the end of the run), the explorer's share of the steps over episodes 1-20 (the paper: the
inSkills were learned "without calling the explorer"), and the run's wall time. ``--seeds``
runs several seeds and summarises them. Writes ``finger_skills[-seed...][-progress-...].json``
and prints the table; the PNG beside it shows, per surface and seed, the episodes from which
the reward criterion holds (strictly and as a 10-episode mean) and from which the explorer
holds the progressor's steps, with the explorer's share of the steps over episodes 1-20.
"""

from __future__ import annotations

import argparse
import json
import time
from copy import deepcopy
from pathlib import Path
from typing import Any

import torch

from tactile_rl.agent import AgentConfig
from tactile_rl.config import ModelConfig
from tactile_rl.envs.finger.scripted import MOVEMENTS
from tactile_rl.envs.finger_world import FingerWorldConfig
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.finger_run import coverage, inskill_names, load_run
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.options.figures import finger_skills_arguments as add_arguments
from tactile_rl.trainers.run import read_metrics
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.stabilisation import stabilisation

EARLY = 20
"""The first episodes, over which the explorer's share of the steps is reported."""


def study_surface(surface: str, episodes: int, seed: int, root: Path,
                  calibration_repetitions: int, progress: str = "max",
                  abstractor: str = "kmeans") -> dict[str, Any]:
    """One surface's run and its numbers (``progress``: the inSkills' progress form;
    ``abstractor``: ``kmeans`` or ``autoencoder``)."""
    config = RunConfig(env="finger-sim", episodes=episodes, seed=seed, checkpoint_every=25,
                       agent=AgentConfig.finger(model=ModelConfig.finger(progress=progress)),
                       finger=FingerWorldConfig(surface=surface,
                                                calibration_repetitions=calibration_repetitions),
                       abstractor="" if abstractor == "kmeans" else abstractor)
    form = "" if progress == ModelConfig().progress else f"-progress-{progress}"
    form += "" if abstractor == "kmeans" else f"-{abstractor}"
    run_dir = root / f"finger-skills-{surface}-seed{seed}-{episodes}{form}"
    wall = None
    if load_run(run_dir) is None:
        start = time.perf_counter()
        explore(config, run_dir)
        wall = time.perf_counter() - start
        (run_dir / "wall_time_s.txt").write_text(f"{wall!r}\n")
    elif (run_dir / "wall_time_s.txt").is_file():
        wall = float((run_dir / "wall_time_s.txt").read_text())
    run = load_run(run_dir)
    assert run is not None
    names, distances = inskill_names(run)
    rows = read_metrics(run_dir / "metrics.csv")
    agent = run.config.agent
    measures = stabilisation(rows, agent.k, agent.r_x, agent.tau_e)
    share = measures.pop("explorer_share")
    half = len(share) // 2
    early = share[:EARLY]
    return {"surface": surface, "run": str(run_dir), "names": names,
            "distances": distances.tolist(), "coverage": coverage(names),
            "channels": list(run.world.channels),
            "stable_from": measures["explorer_takeover_from"], **measures,
            "explorer_share_first_half": sum(share[:half]) / max(half, 1),
            "explorer_share_second_half": sum(share[half:]) / max(len(share) - half, 1),
            f"explorer_share_1_{EARLY}": sum(early) / max(len(early), 1),
            "explorer_episodes": sum(int(r["explorer_calls"]) > 0 for r in rows),
            "abstractor": run.config.abstractor_kind,
            "update_ms": update_cost_ms(run.agent.abstractor, episodes_steps(rows)),
            "wall_time_s": wall}


def episodes_steps(rows: list[dict[str, str]]) -> int:
    """The mean number of observations per episode (the cluster counts' sum), at least 1."""
    totals = [sum(int(c) for c in r["cluster_counts"].split(";") if c) for r in rows]
    return max(1, round(sum(totals) / max(len(totals), 1)))


def update_cost_ms(abstractor: Any, per_episode: int, repeats: int = 5) -> float:
    """The median wall time of one between-episode abstractor update (ms), measured after
    the run on a copy of its final abstractor: the newest ``per_episode`` observations of
    its buffer given again as one episode's (the run's full buffer, its learned state)."""
    times = []
    for _ in range(repeats):
        copy = deepcopy(abstractor)
        newest = copy.buffer.contents()[-per_episode:]
        start = time.perf_counter()
        copy.update(newest)
        times.append((time.perf_counter() - start) * 1e3)
    return sorted(times)[len(times) // 2]


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)
    seeds = list(args.seeds) if args.seeds else [args.seed]
    studies = [study_seed(args, seed) for seed in seeds]
    args.out.mkdir(parents=True, exist_ok=True)
    form = ("" if args.progress == ModelConfig().progress else f"-progress-{args.progress}") + (
        "" if args.abstractor == "kmeans" else f"-{args.abstractor}")
    if len(seeds) == 1:
        summary = studies[0]
        path = args.out / f"finger_skills{'' if seeds[0] == 0 else f'-seed{seeds[0]}'}{form}.json"
    else:
        summary = {"episodes": args.episodes, "seeds": seeds, "progress": args.progress,
                   "abstractor": args.abstractor, "studies": studies, **across_seeds(studies)}
        path = args.out / f"finger_skills-seeds{'-'.join(map(str, seeds))}{form}.json"
        print(f"over seeds {seeds}: free / tap / slide found on "
              f"{summary['runs_with_inskill']} of {summary['runs']} runs; rewards below r_x "
              f"from {summary['rewards_below_r_x_from']}, their 10-episode mean from "
              f"{summary['reward_mean_below_r_x_from']}; the explorer took over from "
              f"{summary['explorer_takeover_from']}; explorer's share of the steps in "
              f"episodes 1-{EARLY}: {summary[f'explorer_share_1_{EARLY}_range']}")
    path.write_text(json.dumps(summary, indent=1) + "\n")
    plot(studies, path.with_suffix(".png"))
    print(f"wrote {path} and {path.with_suffix('.png').name}")
    return 0


def study_seed(args: argparse.Namespace, seed: int) -> dict[str, Any]:
    """Every surface of ``args.surfaces`` with one seed; prints its table."""
    results = [study_surface(s, args.episodes, seed, args.root,
                             args.calibration_repetitions, args.progress, args.abstractor)
               for s in args.surfaces]
    found = {m: sum(bool(r["coverage"][m]) for r in results) for m in MOVEMENTS}
    summary = {"episodes": args.episodes, "seed": seed, "progress": args.progress,
               "abstractor": args.abstractor, "surfaces": results, "surfaces_with_inskill": found,
               "each_on_at_least_4_of_5": all(v >= 4 for v in found.values()),
               "stable_from": {r["surface"]: r["stable_from"] for r in results}}
    print(f"seed {seed}, progress {args.progress}, abstractor {args.abstractor}:")
    print("| surface | " + " | ".join(f"I{j + 1}" for j in range(len(results[0]["names"])))
          + " | free | tap | slide | stable from | names settled | all < r_x from "
            "| 10-episode mean < r_x from "
            f"| explorer share 1-{EARLY} / 1st / 2nd half | update (ms) | wall (s) |")
    for r in results:
        cov = r["coverage"]
        wall = "reused" if r["wall_time_s"] is None else f"{r['wall_time_s']:.1f}"
        print(f"| {r['surface']} | " + " | ".join(r["names"]) + " | "
              + " | ".join(",".join(f"I{j}" for j in cov[m]) or "-" for m in MOVEMENTS)
              + f" | {r['stable_from']} | {r['names_settled_from']} | "
              f"{r['rewards_below_r_x_from']} | {r['reward_mean_below_r_x_from']} | "
              f"{r[f'explorer_share_1_{EARLY}']:.2f} / "
              f"{r['explorer_share_first_half']:.2f} / "
              f"{r['explorer_share_second_half']:.2f} | {r['update_ms']:.1f} | {wall} |")
    print(f"surfaces with an inSkill: {found}; the explorer took over (the inSkills "
          f"stabilised) from episode {summary['stable_from']}")
    return summary


def across_seeds(studies: list[dict[str, Any]]) -> dict[str, Any]:
    """Per measure, every (seed, surface) value by surface, and the counts over runs."""
    runs = [r for study in studies for r in study["surfaces"]]
    by_surface = {key: {r["surface"]: [x[key] for x in runs if x["surface"] == r["surface"]]
                        for r in runs}
                  for key in ("rewards_below_r_x_from", "reward_mean_below_r_x_from",
                              "explorer_takeover_from", f"explorer_share_1_{EARLY}")}
    shares = [r[f"explorer_share_1_{EARLY}"] for r in runs]
    return {"runs": len(runs),
            "runs_with_inskill": {m: sum(bool(r["coverage"][m]) for r in runs)
                                  for m in MOVEMENTS},
            **by_surface,
            f"explorer_share_1_{EARLY}_range": [round(min(shares), 3), round(max(shares), 3)]}



MARKERS = (("rewards_below_r_x_from", "every reward < r_x (strict)", "v"),
           ("reward_mean_below_r_x_from", "10-episode mean < r_x", "o"),
           ("explorer_takeover_from", "explorer takes over", "s"))
"""The stabilisation measures the plot shows: key, label, marker."""


def plot(studies: list[dict[str, Any]], path: Path) -> None:
    """Per surface (rows) and seed (offsets): each measure of ``MARKERS`` as an episode, a
    run where it never holds at the right edge, crossed; beside it the explorer's share."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    surfaces = [r["surface"] for r in studies[0]["surfaces"]]
    episodes = studies[0]["episodes"]
    fig, (when, share) = plt.subplots(1, 2, figsize=(11, 0.8 + 0.7 * len(surfaces)),
                                      sharey=True, gridspec_kw={"width_ratios": [3, 1]})
    offsets = [0.25 * (i - (len(studies) - 1) / 2) for i in range(len(studies))]
    for m, (key, label, marker) in enumerate(MARKERS):
        for i, study in enumerate(studies):
            for row, result in enumerate(study["surfaces"]):
                value = result[key]
                y = row + offsets[i] + (m - 1) * 0.06
                held = value is not None
                when.scatter(value if held else episodes + 3, y, marker=marker if held else "x",
                             color=f"C{m}", s=30, label=label if i == row == 0 else None)
    for i, study in enumerate(studies):
        share.barh([row + offsets[i] for row in range(len(surfaces))],
                   [r[f"explorer_share_1_{EARLY}"] for r in study["surfaces"]], height=0.22,
                   color="C2", alpha=0.4 + 0.2 * i, label=f"seed {study['seed']}")
    when.axvline(episodes, color="grey", lw=0.8)
    when.set_xlim(0, episodes + 6)
    when.set_yticks(range(len(surfaces)), [s.replace("_", " ") for s in surfaces])
    when.invert_yaxis()
    when.set_xlabel(f"episode (x: not within {episodes} episodes); one row per seed "
                    + ", ".join(str(s["seed"]) for s in studies))
    when.legend(fontsize=8, loc="lower left")
    share.set_xlabel(f"explorer's share of steps, episodes 1-{EARLY}")
    share.set_xlim(0, 1)
    share.legend(fontsize=7)
    fig.suptitle(f"When the finger's inSkills stabilise (progress form "
                 f"{studies[0]['progress']}, {studies[0]['abstractor']})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
