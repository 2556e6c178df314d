"""The chain-walk study (DESIGN 2.0): many seeds, both readings.

For every run (k inSkills, 200 episodes, one seed) it measures:

* ``covered``: the first episode whose walk had reached the last state (None if never);
* ``regions``: the inSkill regions after the last episode (sizes in states);
* ``direction``: per inSkill, the share of states outside its region in which its greedy
  action moves toward the region, judged by the model's expected next state E[s' | s, a]
  (a primitive or a module call alike);
* ``explorer_share``: the share of the last 50 episodes in which the progressor's greedy
  choice at the start state was the explorer.

Run: ``python -m trainers.experiments.chain_walk_study [--seeds 20] [--out figures]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path
from typing import Any

import torch

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from trainers.experiments import run_as_script
from trainers.explore import RunConfig, explore, read_metrics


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


def one_run(k: int, seed: int, episodes: int, literal: bool) -> dict[str, Any]:
    agent_config = AgentConfig(k=k)
    if literal:
        agent_config = agent_config.literal()
    config = RunConfig(episodes=episodes, seed=seed, checkpoint_every=episodes,
                       agent=agent_config)
    with tempfile.TemporaryDirectory() as tmp:
        agent = explore(config, Path(tmp))
        rows = read_metrics(Path(tmp) / "metrics.csv")
    last_state = config.chain_walk.n_states - 1
    covered = next((int(r["episode"]) for r in rows if int(r["furthest_so_far"]) == last_state),
                   None)
    assert isinstance(agent.abstractor, EqualDivision)
    edges = agent.abstractor.boundaries().tolist()
    tail = rows[-50:]
    return {
        "k": k, "seed": seed, "literal": literal, "covered": covered,
        "regions": [edges[j + 1] - edges[j] for j in range(k)],
        "direction": toward_share(agent),
        "explorer_share": sum(r["progressor_greedy"] == "X" for r in tail) / len(tail),
        "explorer_calls_last50": sum(int(r["explorer_calls"]) > 0 for r in tail) / len(tail),
    }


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
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--extra-seeds", type=int, default=5, help="seeds for k = 7 and 10")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--out", type=Path, default=Path("figures"))


def run(args: argparse.Namespace) -> int:
    results: dict[str, Any] = {}
    for literal in (False, True):
        label = "literal" if literal else "pinned"
        for k, seeds in ((4, args.seeds), (7, args.extra_seeds), (10, args.extra_seeds)):
            runs = [one_run(k, seed, args.episodes, literal) for seed in range(seeds)]
            summary = summarise(runs)
            results[f"{label}-k{k}"] = {"summary": summary, "runs": runs}
            shown = {key: round(v, 3) if isinstance(v, float) else v
                     for key, v in summary.items()}
            print(f"{label:8s} k={k:2d}: " + ", ".join(f"{key} {v}" for key, v in shown.items()))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "chain_walk_study.json"
    path.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
