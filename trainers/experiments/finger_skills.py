"""The issue's finger acceptance study: which skills curious exploration finds on each surface.

For every surface (seed ``--seed``): a finger exploration run of ``--episodes`` episodes
(made, timed, or reused from ``checkpoints/runs/finger-skills-<surface>-seed<seed>`` when
finished), each inSkill named by its nearest scripted movement class, whether free, tap and
slide each have an inSkill, the episode from which every intrinsic reward stays below r_x,
and the run's wall time. Writes ``finger_skills.json`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import torch

from envs.finger.scripted import MOVEMENTS
from envs.finger.surfaces import SURFACES
from envs.finger_world import FingerWorldConfig
from tactile_rl.agent import AgentConfig
from trainers.experiments import run_as_script
from trainers.experiments.finger_run import coverage, inskill_names, load_run
from trainers.explore import (
    RUNS_ROOT,
    RunConfig,
    explore,
    explorer_greedy_from,
    first_all_below,
    read_metrics,
    stabilisation_episode,
)


def study_surface(surface: str, episodes: int, seed: int, root: Path,
                  calibration_repetitions: int) -> dict[str, Any]:
    """One surface's run and its numbers."""
    config = RunConfig(env="finger-sim", episodes=episodes, seed=seed, checkpoint_every=25,
                       agent=AgentConfig.finger(),
                       finger=FingerWorldConfig(surface=surface,
                                                calibration_repetitions=calibration_repetitions))
    run_dir = root / f"finger-skills-{surface}-seed{seed}-{episodes}"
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
    k, r_x = run.config.agent.k, run.config.agent.r_x
    return {"surface": surface, "run": str(run_dir), "names": names,
            "distances": distances.tolist(), "coverage": coverage(names),
            "channels": list(run.world.channels),
            "stable_from": stabilisation_episode(rows, k, r_x),
            "first_all_below_r_x": first_all_below(rows, k, r_x),
            "explorer_greedy_from": explorer_greedy_from(rows),
            "explorer_episodes": sum(int(r["explorer_calls"]) > 0 for r in rows),
            "wall_time_s": wall}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--surfaces", nargs="+", default=list(SURFACES))
    parser.add_argument("--calibration-repetitions", type=int, default=20)
    parser.add_argument("--root", type=Path, default=RUNS_ROOT)
    parser.add_argument("--out", type=Path, default=Path("figures"))


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)
    results = [study_surface(s, args.episodes, args.seed, args.root,
                             args.calibration_repetitions) for s in args.surfaces]
    found = {m: sum(bool(r["coverage"][m]) for r in results) for m in MOVEMENTS}
    summary = {"episodes": args.episodes, "seed": args.seed, "surfaces": results,
               "surfaces_with_inskill": found,
               "each_on_at_least_4_of_5": all(v >= 4 for v in found.values())}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "finger_skills.json").write_text(json.dumps(summary, indent=1) + "\n")
    print("| surface | " + " | ".join(f"I{j + 1}" for j in range(len(results[0]["names"])))
          + " | free | tap | slide | all < r_x from | wall (s) |")
    for r in results:
        cov = r["coverage"]
        wall = "reused" if r["wall_time_s"] is None else f"{r['wall_time_s']:.1f}"
        print(f"| {r['surface']} | " + " | ".join(r["names"]) + " | "
              + " | ".join(",".join(f"I{j}" for j in cov[m]) or "-" for m in MOVEMENTS)
              + f" | {r['stable_from']} | {wall} |")
    print(f"surfaces with an inSkill: {found}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
