"""``tactile-rl reproduce fig3``: every module's reward, greedy action and max Q (Fig. 3).

After curious exploration on the chain walk (k = 4, 200 episodes by default), per module
(the inSkills and the explorer): the reward region (the model's mean reward r_j over the
transitions that arrive in each state; exp(-c) for the explorer), then the greedy action and
max Q in every state when only primitives are allowed, and when the static action set (with
modules) is allowed.
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from tactile_rl.agent import CuriousAgent
from tactile_rl.agent.problems import novelty
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.chain_walk_run import trained_run
from tactile_rl.trainers.exploration import module_name
from tactile_rl.trainers.options.figures import fig3_arguments as add_arguments


def action_name(agent: CuriousAgent, action: int) -> str:
    if agent.layout.is_primitive(action):
        return ("left", "right")[action]
    return module_name(agent, agent.layout.module_of_action(action))


def reward_regions(agent: CuriousAgent) -> list[list[float]]:
    """Per module (inSkills, explorer): the mean reward of transitions arriving in each s'."""
    model, k = agent.model, agent.config.k
    support = model.support[0].double()  # [S, A, S] (the run's one agent)
    arrivals = support.sum(dim=(0, 1)).clamp(min=1)
    regions = [((model.r[0, j] * support).sum(dim=(0, 1)) / arrivals).tolist()
               for j in range(k)]
    regions.append(novelty(model, agent.layout.n_primitives)[0].tolist())
    return regions


def figure_data(agent: CuriousAgent) -> dict:
    modules = [*range(agent.config.k), agent.layout.explorer]
    data: dict = {"modules": [module_name(agent, m) for m in modules],
                  "reward": reward_regions(agent)}
    for label, primitives_only in (("primitives_only", True), ("with_modules", False)):
        result = agent.solve(primitives_only=primitives_only)
        allowed = agent.layout.static_actions(primitives_only)
        rows = []
        for m in modules:
            q = result.q[0, m].masked_fill(~allowed[m], float("-inf"))
            rows.append({"greedy": [action_name(agent, int(a)) for a in result.policy[0, m]],
                         "max_q": q.max(dim=-1).values.tolist()})
        data[label] = rows
    return data


def plot(data: dict, path) -> None:
    modules = data["modules"]
    fig, axes = plt.subplots(3, len(modules), figsize=(3.6 * len(modules), 8), squeeze=False)
    colours = {"left": "tab:blue", "right": "tab:red"}
    for c, name in enumerate(modules):
        states = range(1, len(data["reward"][c]) + 1)
        axes[0, c].bar(states, data["reward"][c], color="grey")
        axes[0, c].set_title(f"{name}: reward", fontsize=10)
        for r, label in ((1, "primitives_only"), (2, "with_modules")):
            row = data[label][c]
            bar_colours = [colours.get(g, "tab:green") for g in row["greedy"]]
            axes[r, c].bar(states, row["max_q"], color=bar_colours)
            for s, g, value in zip(states, row["greedy"], row["max_q"], strict=True):
                if g not in colours:  # the module the greedy action calls, above its bar
                    axes[r, c].annotate(g, (s, max(value, 0.0)), xytext=(0, 1),
                                        textcoords="offset points", ha="center",
                                        va="bottom", fontsize=7)
            axes[r, c].margins(y=0.12)
            axes[r, c].set_title(f"{name}: max Q ({label.replace('_', ' ')})", fontsize=10)
    for ax in axes.flat:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in axes[-1]:
        ax.set_xlabel("state")
    key = [Patch(color=colours["right"], label="greedy action: right"),
           Patch(color=colours["left"], label="left"),
           Patch(color="tab:green", label="a module (named above the bar)")]
    fig.legend(handles=key, loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    agent, config, run_dir = trained_run(args)
    data = {"run": str(run_dir), "episodes": config.episodes, **figure_data(agent)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fig3.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / "fig3.png")
    print(f"fig3: wrote {args.out / 'fig3.png'} and fig3.json (run {run_dir})")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
