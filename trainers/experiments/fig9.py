"""``tactile-rl reproduce fig9``: intrinsic reward per inSkill over episodes on the finger (Fig. 9).

From a finger exploration run's metrics: each inSkill's intrinsic reward (its progress, the
progressor's reward for calling it), the r_x line, the episodes in which the progressor ran
the explorer, and when the inSkills stabilised (every intrinsic reward below r_x from then on;
also: from when the progressor's greedy choice stays the explorer).
Each inSkill is named by its nearest scripted movement class (free, tap, slide).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from trainers.experiments import run_as_script
from trainers.experiments.finger_run import add_run_arguments, inskill_names, trained_run
from trainers.explore import (
    explorer_greedy_from,
    first_all_below,
    read_metrics,
    stabilisation_episode,
)


def figure_data(rows: list[dict[str, str]], k: int, r_x: float) -> dict[str, Any]:
    """The numbers Figure 9 plots, from a run's metrics rows."""
    return {
        "episode": [int(r["episode"]) for r in rows],
        "intrinsic_reward": [[float(r[f"intrinsic_reward_{j}"]) for r in rows]
                             for j in range(k)],
        "explorer_episodes": [int(r["episode"]) for r in rows if int(r["explorer_calls"]) > 0],
        "r_x": r_x,
        "first_all_below_r_x": first_all_below(rows, k, r_x),
        "stable_from": stabilisation_episode(rows, k, r_x),
        "explorer_greedy_from": explorer_greedy_from(rows),
    }


def plot(data: dict[str, Any], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(9, 4))
    for j, series in enumerate(data["intrinsic_reward"]):
        ax.plot(data["episode"], series, label=f"I{j + 1} ({data['names'][j]})")
    ax.axhline(data["r_x"], color="black", linestyle="--", linewidth=0.8, label="r_x")
    ax.scatter(data["explorer_episodes"], [0.0] * len(data["explorer_episodes"]), marker="|",
               color="black", label="explorer ran")
    if data["stable_from"] is not None:
        ax.axvline(data["stable_from"], color="tab:grey", linewidth=0.8,
                   label=f"all below r_x from episode {data['stable_from']}")
    ax.set_xlabel("episode")
    ax.set_ylabel("intrinsic reward")
    ax.set_title(f"curious exploration of the simulated finger on {data['surface']}")
    ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_run_arguments(parser)


def run(args: argparse.Namespace) -> int:
    finger = trained_run(args)
    config = finger.config
    rows = read_metrics(finger.run_dir / "metrics.csv")
    names, distances = inskill_names(finger)
    data = {"run": str(finger.run_dir), "surface": config.finger.surface,
            "abstractor": config.abstractor_kind, "names": names,
            "distances_to_free_tap_slide": distances.tolist(),
            **figure_data(rows, config.agent.k, config.agent.r_x)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fig9.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / "fig9.png")
    print(f"fig9: wrote {args.out / 'fig9.png'} and fig9.json (run {finger.run_dir}); "
          f"inSkills {', '.join(f'I{j + 1}={n}' for j, n in enumerate(names))}; all below "
          f"r_x from episode {data['stable_from']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
