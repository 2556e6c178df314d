"""``tactile-rl reproduce fig9``: intrinsic reward per inSkill over episodes on the finger (Fig. 9).

From a finger exploration run's metrics: each inSkill's intrinsic reward (its progress, the
progressor's reward for calling it), the r_x line, the share of the progressor's steps that
went to the explorer, and the stabilisation episode: from then on the explorer holds the
majority of the progressor's steps over the last 10 episodes (``tactile_rl.trainers.stabilisation``;
the paper: "the inSkills stabilize, and the exploring module takes over"). The JSON also has
the reward criterion (every intrinsic reward below r_x from then on), which the default
``max`` progress form meets from episode 1 (docs/finger-curiosity.md).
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

from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.finger_run import inskill_names, trained_run
from tactile_rl.trainers.options.figures import fig9_arguments as add_arguments
from tactile_rl.trainers.run import read_metrics
from tactile_rl.trainers.stabilisation import stabilisation


def figure_data(rows: list[dict[str, str]], k: int, r_x: float, tau_e: int) -> dict[str, Any]:
    """The numbers Figure 9 plots, from a run's metrics rows."""
    measures = stabilisation(rows, k, r_x, tau_e)
    return {
        "episode": [int(r["episode"]) for r in rows],
        "intrinsic_reward": [[float(r[f"intrinsic_reward_{j}"]) for r in rows]
                             for j in range(k)],
        "explorer_episodes": [int(r["episode"]) for r in rows if int(r["explorer_calls"]) > 0],
        "r_x": r_x,
        "stable_from": measures["explorer_takeover_from"],
        **measures,
    }


def plot(data: dict[str, Any], path: Path) -> None:
    fig, (ax, share) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True,
                                    gridspec_kw={"height_ratios": (3, 1)})
    for j, series in enumerate(data["intrinsic_reward"]):
        ax.plot(data["episode"], series, label=f"I{j + 1} ({data['names'][j]})")
    ax.axhline(data["r_x"], color="black", linestyle="--", linewidth=0.8, label="r_x")
    top = max([data["r_x"], *(v for series in data["intrinsic_reward"] for v in series)])
    ax.set_ylim(0, 1.4 * top)  # room for the legend above the curves
    if data["explorer_share"]:
        share.bar(data["episode"], data["explorer_share"], width=1.0, color="tab:grey")
    share.axhline(data["takeover_share"], color="black", linestyle=":", linewidth=0.8)
    if data["stable_from"] is not None:
        for axis in (ax, share):
            axis.axvline(data["stable_from"], color="tab:red", linewidth=0.8)
        ax.plot([], [], color="tab:red", linewidth=0.8,
                label=f"explorer takes over: episode {data['stable_from']}")
    ax.set_ylabel("intrinsic reward")
    ax.set_title(f"curious exploration of the simulated finger on {data['surface']}")
    ax.legend(fontsize=8, ncol=4, loc="upper center")
    share.set_ylim(0, 1)
    share.set_ylabel("explorer's\nshare of steps", fontsize=8)
    share.set_xlabel("episode")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    finger = trained_run(args)
    config = finger.config
    rows = read_metrics(finger.run_dir / "metrics.csv")
    names, distances = inskill_names(finger)
    data = {"run": str(finger.run_dir), "surface": config.finger.surface,
            "abstractor": config.abstractor_kind, "names": names,
            "distances_to_free_tap_slide": distances.tolist(),
            **figure_data(rows, config.agent.k, config.agent.r_x, config.agent.tau_e)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fig9.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / "fig9.png")
    takeover = (f"the explorer took over (the inSkills stabilised) from episode "
                f"{data['stable_from']}" if data["stable_from"] is not None else
                "the inSkills did not stabilise (the explorer did not take over)")
    print(f"fig9: wrote {args.out / 'fig9.png'} and fig9.json (run {finger.run_dir}); "
          f"inSkills {', '.join(f'I{j + 1}={n}' for j, n in enumerate(names))}; {takeover}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
