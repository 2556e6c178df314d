"""The chain-walk study (docs/design.md#validation): many seeds, both readings.

For every run (k inSkills, 200 episodes, one seed) it measures:

* ``covered``: the first episode whose walk had reached the last state (None if never);
* ``regions``: the inSkill regions after the last episode (sizes in states);
* ``direction``: per inSkill, the share of states outside its region in which its greedy
  action moves toward the region, judged by the model's expected next state E[s' | s, a]
  (a primitive or a module call alike);
* ``explorer_share``: the share of the last 50 episodes in which the progressor's greedy
  choice at the start state was the explorer;
* when the inSkills stabilise (:mod:`tactile_rl.trainers.stabilisation`): ``rewards_below_r_x_from``
  (the paper's criterion: every inSkill's intrinsic reward below r_x to the end of the run),
  ``explorer_takeover_from`` (the explorer holds the majority of the progressor's steps over
  the last 10 episodes to the end) and the explorer's share of the steps in episodes 1-20.

``--progress`` sets the inSkills' progress form of the pinned reading (the literal reading
always uses Eq. 10's sum, so it runs only with the default form).

The runs go to ``--workers`` local processes (default 2) or, with ``--ray [ADDRESS]``, to Ray
(:mod:`tactile_rl.trainers.executors`); each finished run's measures are kept in
``<out>/chain_walk_study[-progress-<form>].units/`` and ``--resume`` runs only the missing
ones (:mod:`tactile_rl.trainers.units`). A run's measures do not depend on where it ran.

Run: ``python -m tactile_rl.trainers.experiments.chain_walk_study [--seeds 20] [--progress
per-state]
[--out figures]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.config import ModelConfig
from tactile_rl.trainers.executors import executor_from_args
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.options.figures import chain_walk_study_arguments as add_arguments
from tactile_rl.trainers.run import read_metrics
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.run_summary import coverage_episode
from tactile_rl.trainers.stabilisation import stabilisation
from tactile_rl.trainers.units import UnitStore, run_units

EARLY = 20
"""The first episodes, over which the explorer's share of the steps is reported."""
STABLE_FROM = ("rewards_below_r_x_from", "reward_mean_below_r_x_from", "explorer_takeover_from")
"""The stabilisation measures summarised over seeds (:mod:`tactile_rl.trainers.stabilisation`)."""


def toward_share(agent: CuriousAgent) -> list[float]:
    """Per inSkill: share of outside states whose greedy action moves toward the region."""
    assert isinstance(agent.abstractor, EqualDivision)
    edges = agent.abstractor.boundaries().tolist()
    p = agent.model.p[0]  # [S, A, S] (the run's one agent)
    states = torch.arange(agent.n_states, dtype=torch.float64)
    shares = []
    for j in range(agent.config.k):
        low, high = edges[j], edges[j + 1]
        toward, outside = 0, 0
        for s in range(agent.n_states):
            if low <= s < high:
                continue
            outside += 1
            a = int(agent.policy[0, j, s])
            row = p[s, a]
            if row.sum() == 0:
                continue  # never tried: no direction
            expected = float((row * states).sum())
            toward += int(expected > s if s < low else expected < s)
        shares.append(toward / outside if outside else 1.0)
    return shares


def one_run(k: int, seed: int, episodes: int, literal: bool,
            progress: str = "max") -> dict[str, Any]:
    agent_config = AgentConfig(k=k, model=ModelConfig(progress=progress))  # type: ignore[arg-type]
    if literal:
        agent_config = agent_config.literal()
    config = RunConfig(episodes=episodes, seed=seed, checkpoint_every=episodes,
                       agent=agent_config)
    with tempfile.TemporaryDirectory() as tmp:
        agent = explore(config, Path(tmp))
        rows = read_metrics(Path(tmp) / "metrics.csv")
    covered = coverage_episode(rows, config.chain_walk.n_states)
    assert isinstance(agent.abstractor, EqualDivision)
    edges = agent.abstractor.boundaries().tolist()
    tail = rows[-50:]
    measures = stabilisation(rows, k, agent_config.r_x, agent_config.tau_e)
    share = measures["explorer_share"][:EARLY]
    return {
        "k": k, "seed": seed, "literal": literal, "covered": covered,
        "regions": [edges[j + 1] - edges[j] for j in range(k)],
        "direction": toward_share(agent),
        "explorer_share": sum(r["progressor_greedy"] == "X" for r in tail) / len(tail),
        "explorer_calls_last50": sum(int(r["explorer_calls"]) > 0 for r in tail) / len(tail),
        "rewards_below_r_x_from": measures["rewards_below_r_x_from"],
        "reward_mean_below_r_x_from": measures["reward_mean_below_r_x_from"],
        "explorer_takeover_from": measures["explorer_takeover_from"],
        f"explorer_share_1_{EARLY}": sum(share) / max(len(share), 1),
    }


Job = tuple[int, int, int, bool, str]
"""One run: k, seed, episodes, literal, progress form."""


def one_job(job: Job) -> dict[str, Any]:
    """:func:`one_run` of a job tuple (a unit of the executor)."""
    return one_run(*job)


def summarise(runs: list[dict[str, Any]], by_episode: int = 120) -> dict[str, Any]:
    covered = [r["covered"] for r in runs]
    reached = [c for c in covered if c is not None]
    covered_runs = [r for r in runs if r["covered"] is not None]
    directions = [d for r in runs for d in r["direction"]]
    return {
        "runs": len(runs),
        f"covered_by_episode_{by_episode}": sum(c is not None and c <= by_episode
                                                 for c in covered),
        "covered_in_200": len(reached),
        "median_covered_episode": statistics.median(reached) if reached else None,
        "regions_all_equal_in_covered": all(
            all(abs(size - 20 / r["k"]) < 1e-9 for size in r["regions"]) for r in covered_runs),
        "direction_min": min(directions), "direction_mean": statistics.fmean(directions),
        "direction_per_inskill": [statistics.fmean(r["direction"][j] for r in runs)
                                  for j in range(runs[0]["k"])],
        "explorer_share_min": min(r["explorer_share"] for r in runs),
        "explorer_share_median": statistics.median(r["explorer_share"] for r in runs),
        **{f"{key}_median": _median_or_none([r[key] for r in runs])
           for key in STABLE_FROM},
        **{f"{key}_never": sum(r[key] is None for r in runs) for key in STABLE_FROM},
        f"explorer_share_1_{EARLY}_mean": statistics.fmean(r[f"explorer_share_1_{EARLY}"]
                                                          for r in runs),
    }


def _median_or_none(values: list[int | None]) -> float | None:
    """The median of the values that are not None (None if there are none)."""
    found = [v for v in values if v is not None]
    return statistics.median(found) if found else None


def run(args: argparse.Namespace) -> int:
    executor = executor_from_args(args)
    results: dict[str, Any] = {}
    default = args.progress == ModelConfig().progress
    groups = [("literal" if literal else "pinned", literal, k, seeds)
              for literal in ((False, True) if default else (False,))
              for k, seeds in ((4, args.seeds), (7, args.extra_seeds), (10, args.extra_seeds))]
    jobs = [(f"{label}-k{k}-seed{seed}", (k, seed, args.episodes, literal, args.progress))
            for label, literal, k, seeds in groups for seed in range(seeds)]
    name = ("chain_walk_study" if default
            else f"chain_walk_study-progress-{args.progress}")
    store = UnitStore(args.out / f"{name}.units",
                      {"episodes": args.episodes, "progress": args.progress}, args.resume)
    start = time.perf_counter()

    def progress(key: str, _: object, done: int, total: int) -> None:
        print(f"chain-walk-study: {done}/{total} {key} ({time.perf_counter() - start:.0f} s)",
              flush=True)

    measured = run_units(one_job, jobs, executor, store, progress)
    for label, _, k, seeds in groups:
        runs = [measured[f"{label}-k{k}-seed{seed}"] for seed in range(seeds)]
        summary = summarise(runs)
        results[f"{label}-k{k}"] = {"summary": summary, "runs": runs}
        shown = {key: round(v, 3) if isinstance(v, float) else v for key, v in summary.items()}
        print(f"{label:8s} k={k:2d}: " + ", ".join(f"{key} {v}" for key, v in shown.items()))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"{name}.json"
    path.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
