"""``tactile-rl reproduce fig7``: k-means accuracy on free, tap and slide, per surface (Fig. 7).

For each surface the spectra (dB, the three automatically chosen channels) of the scripted
free, tap and slide movements are clustered by k-means with k = 3, 4 and 5; each cluster is
assigned the movement with most samples in it and the accuracy is the fraction of samples
whose cluster's movement is their own (paper section 3.2.1: above 90%). The accuracy is
reported for the best-inertia clustering of seed ``--seed`` and, as a spread, over 10 seeds.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.finger_data import (
    choose_channels,
    kmeans,
    majority_prediction,
    movement_spectra,
    record_all,
    repetitions_of,
    write_json,
)
from tactile_rl.trainers.options.figures import FIG7_KS as KS
from tactile_rl.trainers.options.figures import fig7_arguments as add_arguments


def run(args: argparse.Namespace) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    torch.set_num_threads(1)  # tiny tensors: extra threads only contend (10 ms per rfft)
    reps = repetitions_of(args)
    recordings = record_all(reps, args.seed, None if args.no_cache else args.cache)
    channels = choose_channels(recordings)
    result: dict[str, dict[str, dict[str, float]]] = {}
    for name, recording in recordings.items():
        spectra, labels = movement_spectra(recording, channels)
        x = spectra.reshape(len(spectra), -1)
        result[name] = {}
        for k in KS:
            accs = [float((majority_prediction(kmeans(x, k, seed=s), labels) == labels).mean())
                    for s in range(args.seed, args.seed + 10)]
            result[name][str(k)] = {"accuracy": accs[0], "min_over_10_seeds": min(accs),
                                    "mean_over_10_seeds": float(np.mean(accs))}
    fig, ax = plt.subplots(figsize=(7, 3.5))
    width = 0.25
    for i, k in enumerate(KS):
        values = [result[n][str(k)]["accuracy"] for n in result]
        ax.bar(np.arange(len(result)) + (i - 1) * width, values, width, label=f"k = {k}")
    ax.axhline(0.9, color="k", lw=0.8, ls="--")
    ax.set_xticks(np.arange(len(result)), [n.replace("_", " ") for n in result])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("accuracy (free / tap / slide)")
    ax.set_title(f"k-means on MEMS spectra, {reps} repetitions per movement")
    ax.legend(loc="lower right")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "fig7.png", dpi=120)
    plt.close(fig)
    write_json(args.out / "fig7.json", {
        "repetitions": reps, "seed": args.seed, "channels": list(channels),
        "accuracy": result})
    worst = min(v["accuracy"] for r in result.values() for v in r.values())
    print(f"fig7: channels {channels}; lowest accuracy over surfaces and k: {worst:.3f}; "
          f"wrote {args.out / 'fig7.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
