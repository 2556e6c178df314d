"""``tactile-rl reproduce fig10``: each inSkill's cluster and policy on the finger (Fig. 10).

Per inSkill, from a finished finger exploration run: the cluster mean spectrum of each kept
channel (dB) beside the nearest scripted movement's reference spectrum, and the inSkill's
max Q-value and greedy action in each of the 6 x 6 states (rows: the MCP encoder's bin, 0
at the top; columns: the PDIP encoder's bin, 0 at the left). Actions are the
8 primitives (MCP f/e/- flex, extend, hold; PDIP p/r/- pull, release, hold) or a call of
another inSkill (I1..I5) or of the explorer (X). Each inSkill is named by its nearest scripted
movement class (free, tap, slide).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from tactile_rl.envs.finger.scripted import MOVEMENTS
from tactile_rl.envs.finger.simulation import PRIMITIVE_NAMES, PRIMITIVES
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.finger_run import (
    FingerRun,
    coverage,
    inskill_names,
    trained_run,
)
from tactile_rl.trainers.options.figures import fig10_arguments as add_arguments

_MCP = {1: "f", -1: "e", 0: "-"}
_PDIP = {1: "p", -1: "r", 0: "-"}
PRIMITIVE_LABELS = tuple(_MCP[m] + _PDIP[p] for m, p in PRIMITIVES)
"""Two-letter labels of the primitives: MCP (f/e/-) then PDIP (p/r/-)."""


def action_key() -> str:
    """The legend of the greedy-action codes: each primitive's code and name, the modules."""
    codes = ", ".join(f"{code} {name}" for code, name in
                      zip(PRIMITIVE_LABELS, PRIMITIVE_NAMES, strict=True))
    return (f"greedy actions: MCP (f flex, e extend, - hold) then PDIP tendon (p pull, "
            f"r release, - hold): {codes}; X calls the explorer, Ij inSkill j")


def action_label(run: FingerRun, action: int) -> str:
    layout = run.agent.layout
    if layout.is_primitive(action):
        return PRIMITIVE_LABELS[action]
    module = layout.module_of_action(action)
    return "X" if module == layout.explorer else f"I{module + 1}"


def figure_data(run: FingerRun) -> dict[str, Any]:
    """The numbers Figure 10 plots."""
    agent, world, config = run.agent, run.world, run.config
    k, n = config.agent.k, world.simulation.config.n_bins
    names, distances = inskill_names(run)
    assert agent.abstractor is not None, "a finger run always has an abstractor (k >= 1)"
    centres = agent.abstractor.centres().double().reshape(k, len(world.channels), -1)
    references = world.movement_references.reshape(len(MOVEMENTS), len(world.channels), -1)
    allowed = agent.layout.static_actions()
    q = agent.q[0].clone()  # the run's one agent
    inskills = []
    for j in range(k):
        values = q[j].masked_fill(~allowed[j][None], -np.inf).amax(-1)  # [S]
        greedy = agent.policy[0, j].tolist()
        inskills.append({
            "inskill": j + 1, "name": names[j],
            "distances": dict(zip(MOVEMENTS, distances[j].tolist(), strict=True)),
            "mean_spectrum_db": centres[j].tolist(),
            "max_q": values.reshape(n, n).tolist(),
            "greedy_action": [[action_label(run, greedy[r * n + c]) for c in range(n)]
                              for r in range(n)],
        })
    return {
        "run": str(run.run_dir), "surface": config.finger.surface,
        "abstractor": config.abstractor_kind, "episodes": int(agent.episode),
        "channels": list(world.channels),
        "frequencies_hz": world.spectrum_config.frequencies_hz().tolist(),
        "reference_spectra_db": {m: references[i].tolist() for i, m in enumerate(MOVEMENTS)},
        "inskills": inskills, "names": names, "coverage": coverage(names),
        "grid": "rows: MCP encoder bin 0..5 (top to bottom); columns: PDIP encoder bin 0..5",
    }


def plot(data: dict[str, Any], path: Path) -> None:
    inskills = data["inskills"]
    k = len(inskills)
    freqs = np.asarray(data["frequencies_hz"])
    fig, axes = plt.subplots(k, 2, figsize=(9, 2.6 * k), squeeze=False,
                             gridspec_kw={"width_ratios": [1.6, 1.0]})
    for j, skill in enumerate(inskills):
        left, right = axes[j]
        reference = np.asarray(data["reference_spectra_db"][skill["name"]])
        for c, channel in enumerate(data["channels"]):
            line, = left.plot(freqs, skill["mean_spectrum_db"][c], linewidth=1.0,
                              label=f"channel {channel}")
            left.plot(freqs, reference[c], linestyle=":", color=line.get_color(), linewidth=0.8)
        left.set_title(f"I{skill['inskill']}: cluster mean (dotted: scripted {skill['name']})",
                       fontsize=9)
        left.set_ylabel("dB")
        if j == 0:
            left.legend(fontsize=7)
        if j == k - 1:
            left.set_xlabel("frequency (Hz)")
        values = np.asarray(skill["max_q"], dtype=np.float64)
        image = right.imshow(values, cmap="viridis")
        for r, row in enumerate(skill["greedy_action"]):
            for c, label in enumerate(row):
                right.text(c, r, label, ha="center", va="center", fontsize=7, color="white")
        right.set_title(f"I{skill['inskill']} ({skill['name']}): max Q, greedy action",
                        fontsize=9)
        right.set_xlabel("PDIP bin")
        right.set_ylabel("MCP bin")
        fig.colorbar(image, ax=right, fraction=0.046)
    fig.suptitle(f"inSkills after {data['episodes']} episodes on {data['surface']}")
    fig.text(0.5, 0.005, action_key(), ha="center", va="bottom", fontsize=8, wrap=True)
    fig.tight_layout(rect=(0, 0.45 / fig.get_figheight(), 1, 1))  # room for the key
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    finger = trained_run(args)
    data = figure_data(finger)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fig10.json").write_text(json.dumps(data, indent=1) + "\n")
    plot(data, args.out / "fig10.png")
    print(f"fig10: wrote {args.out / 'fig10.png'} and fig10.json (run {finger.run_dir}); "
          f"inSkills {', '.join(f'I{j + 1}={n}' for j, n in enumerate(data['names']))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
