"""``tactile-rl reproduce fig11``: 10-means over 7 classes, with the confusion matrix (Fig. 11).

The classes are free, tap, and slide on each of the five surfaces. Free and tap pool the
first ``repetitions / 5`` repetitions of each surface, so all seven classes have as many
samples (the paper's chance level of 14% = 1/7 implies balanced classes). Spectra (dB, the
three automatically chosen channels) are clustered by 10-means; each cluster predicts its
majority class (paper: 92% overall). The confusion matrix counts true class (rows) against
predicted class (columns). The overall accuracy is given for seed ``--seed`` and as a spread
over 10 seeds.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from trainers.experiments import run_as_script
from trainers.experiments.finger_data import (
    add_common_arguments,
    choose_channels,
    kmeans,
    majority_prediction,
    movement_spectra,
    record_all,
    repetitions_of,
    write_json,
)

K = 10


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)


def dataset(reps: int, seed: int, cache: object) -> tuple[np.ndarray, np.ndarray, list[str],
                                                          tuple[int, ...]]:
    recordings = record_all(reps, seed, cache)  # type: ignore[arg-type]
    channels = choose_channels(recordings)
    names = ["free", "tap"] + [f"slide {n.replace('_', ' ')}" for n in recordings]
    per_surface = max(1, reps // len(recordings))
    xs, ys = [], []
    for i, recording in enumerate(recordings.values()):
        spectra, labels = movement_spectra(recording, channels)
        keep = labels == 2
        for movement in (0, 1):
            keep[np.flatnonzero(labels == movement)[:per_surface]] = True
        xs.append(spectra[keep].reshape(int(keep.sum()), -1))
        ys.append(np.where(labels[keep] == 2, 2 + i, labels[keep]))
    return np.concatenate(xs), np.concatenate(ys), names, channels


def run(args: argparse.Namespace) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    torch.set_num_threads(1)  # tiny tensors: extra threads only contend (10 ms per rfft)
    reps = repetitions_of(args)
    x, y, names, channels = dataset(reps, args.seed, None if args.no_cache else args.cache)
    k = min(K, len(x))
    accs = []
    confusion = np.zeros((len(names), len(names)), dtype=np.int64)
    for s in range(args.seed, args.seed + 10):
        prediction = majority_prediction(kmeans(x, k, seed=s), y)
        accs.append(float((prediction == y).mean()))
        if s == args.seed:
            for t, p in zip(y, prediction, strict=True):
                confusion[t, p] += 1
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    share = confusion / np.maximum(confusion.sum(1, keepdims=True), 1)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    for i in range(len(names)):
        for j in range(len(names)):
            if confusion[i, j]:
                ax.text(j, i, str(confusion[i, j]), ha="center", va="center",
                        color="white" if share[i, j] > 0.5 else "black", fontsize=8)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("predicted (majority class of the cluster)")
    ax.set_ylabel("true")
    ax.set_title(f"10-means over 7 classes: accuracy {accs[0]:.1%} (chance {1 / 7:.0%})")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "fig11.png", dpi=120)
    plt.close(fig)
    write_json(args.out / "fig11.json", {
        "repetitions": reps, "seed": args.seed, "k": k, "channels": list(channels),
        "classes": names, "samples_per_class": np.bincount(y).tolist(),
        "accuracy": accs[0], "accuracy_over_10_seeds": accs,
        "per_class_accuracy": dict(zip(names, np.diag(share).round(4).tolist(), strict=True)),
        "confusion": confusion.tolist()})
    print(f"fig11: accuracy {accs[0]:.3f} (10 seeds: min {min(accs):.3f}, "
          f"mean {np.mean(accs):.3f}); wrote {args.out / 'fig11.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
