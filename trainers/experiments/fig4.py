"""``tactile-rl reproduce fig4``: intrinsic reward per inSkill over episodes (Fig. 4).

From the exploration run's metrics: each inSkill's intrinsic reward (its progress, the
progressor's reward for calling it), the r_x line, the episodes in which the progressor ran
the explorer, the cluster boundaries of the abstractor and the furthest state reached.
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.ticker import MaxNLocator

from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.chain_walk_run import trained_run
from tactile_rl.trainers.options.figures import fig4_arguments as add_arguments
from tactile_rl.trainers.run import read_metrics


def figure_data(rows: list[dict[str, str]], k: int, r_x: float) -> dict:
    return {
        "episode": [int(r["episode"]) for r in rows],
        "intrinsic_reward": [[float(r[f"intrinsic_reward_{j}"]) for r in rows] for j in range(k)],
        "explorer_episodes": [int(r["episode"]) for r in rows if int(r["explorer_calls"]) > 0],
        "boundaries": [[float(b) for b in r["boundaries"].split(";")] for r in rows],
        "furthest_so_far": [int(r["furthest_so_far"]) for r in rows],
        "r_x": r_x,
    }


def plot(data: dict, path) -> None:
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for j, series in enumerate(data["intrinsic_reward"]):
        top.plot(data["episode"], series, label=f"I{j + 1}")
    top.axhline(data["r_x"], color="black", linestyle="--", linewidth=0.8, label="r_x")
    top.scatter(data["explorer_episodes"], [0.0] * len(data["explorer_episodes"]), marker="|",
                color="black", label="explorer ran")
    top.set_ylabel("intrinsic reward")
    top.legend(fontsize=8, ncol=3)
    edges = list(zip(*data["boundaries"], strict=True))
    for edge in edges[1:-1]:
        bottom.step(data["episode"], [e + 0.5 for e in edge], where="post", color="tab:grey")
    bottom.step(data["episode"], [f + 1 for f in data["furthest_so_far"]], where="post",
                color="tab:red", label="furthest state so far")
    bottom.set_ylabel("cluster boundaries (state)")
    bottom.set_xlabel("episode")
    bottom.legend(fontsize=8)
    for axis in (bottom.xaxis, bottom.yaxis):  # episodes and states are whole numbers
        axis.set_major_locator(MaxNLocator(integer=True))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    _, config, run_dir = trained_run(args)
    rows = read_metrics(run_dir / "metrics.csv")
    data = {"run": str(run_dir), **figure_data(rows, config.agent.k, config.agent.r_x)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fig4.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / "fig4.png")
    print(f"fig4: wrote {args.out / 'fig4.png'} and fig4.json (run {run_dir})")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
