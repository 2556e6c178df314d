"""``tactile-rl reproduce fig11``: k-means over 7 classes, with the confusion matrix (Fig. 11).

The classes are free, tap, and slide on each of the five surfaces. The paper clusters the
recordings of its Figures 6 and 7, "50 repetitions of each of these movements in setups with
five different surfaces": every window, so 250 free, 250 tap and 5 x 50 slides with the
default 50 repetitions (``--protocol all``, the default). Its chance level of 14% is that of
a uniform guess among 7 classes whatever their balance. ``--protocol balanced`` keeps only the
first ``repetitions / 5`` free and tap windows of each surface, so that all seven classes have
as many samples.

Spectra (dB, the three automatically chosen channels) are clustered by k-means; each cluster
predicts its majority class (paper: 92% overall with k = 10). The confusion matrix (k = 10)
counts true class (rows) against predicted class (columns), summed over the 10 clustering
seeds ``--seed`` to ``--seed + 9`` (one seed can cluster every window right and show nothing
of what is confused); the overall accuracy is given per seed for each k of ``--k`` (default
7, 10 and 15). The PNG and
JSON are ``fig11.*`` (all windows) or ``fig11-balanced.*``.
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
from tactile_rl.trainers.options.figures import FIG11_K as K
from tactile_rl.trainers.options.figures import FIG11_PROTOCOLS as PROTOCOLS
from tactile_rl.trainers.options.figures import fig11_arguments as add_arguments

SEEDS = 10


def dataset(reps: int, seed: int, cache: object, protocol: str = "all"
            ) -> tuple[np.ndarray, np.ndarray, list[str], tuple[int, ...]]:
    """Spectra ``[n, channels * 63]``, classes ``[n]``, the class names and the channels."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}; got {protocol!r}")
    recordings = record_all(reps, seed, cache)  # type: ignore[arg-type]
    channels = choose_channels(recordings)
    names = ["free", "tap"] + [f"slide {n.replace('_', ' ')}" for n in recordings]
    per_surface = max(1, reps // len(recordings))
    xs, ys = [], []
    for i, recording in enumerate(recordings.values()):
        spectra, labels = movement_spectra(recording, channels)
        keep = labels == 2
        for movement in (0, 1):
            chosen = np.flatnonzero(labels == movement)
            keep[chosen if protocol == "all" else chosen[:per_surface]] = True
        xs.append(spectra[keep].reshape(int(keep.sum()), -1))
        ys.append(np.where(labels[keep] == 2, 2 + i, labels[keep]))
    return np.concatenate(xs), np.concatenate(ys), names, channels


def confusions(confusion: np.ndarray, names: list[str], top: int = 3
               ) -> list[dict[str, object]]:
    """The ``top`` largest off-diagonal cells: what the clustering confuses most."""
    off = confusion.copy()
    np.fill_diagonal(off, 0)
    cells = sorted(((int(off[i, j]), i, j) for i in range(len(names))
                    for j in range(len(names)) if off[i, j]), reverse=True)[:top]
    return [{"true": names[i], "predicted": names[j], "count": n,
             "share_of_true": n / int(confusion[i].sum())} for n, i, j in cells]


def run(args: argparse.Namespace) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    torch.set_num_threads(1)  # tiny tensors: extra threads only contend (10 ms per rfft)
    reps = repetitions_of(args)
    ks = sorted(set(args.k) | {K})
    x, y, names, channels = dataset(reps, args.seed, None if args.no_cache else args.cache,
                                    args.protocol)
    if any(not 1 <= k <= len(x) for k in ks):
        raise ValueError(f"--k must lie in [1, {len(x)}] (the windows), got {args.k}")
    accuracy: dict[int, list[float]] = {}
    confusion = np.zeros((len(names), len(names)), dtype=np.int64)
    for k in ks:
        accuracy[k] = []
        for s in range(args.seed, args.seed + SEEDS):
            prediction = majority_prediction(kmeans(x, k, seed=s), y)
            accuracy[k].append(float((prediction == y).mean()))
            if k == K:
                for t, p in zip(y, prediction, strict=True):
                    confusion[t, p] += 1
    share = confusion / np.maximum(confusion.sum(1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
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
    ax.set_title(f"{K}-means over 7 classes, {args.protocol} windows, {SEEDS} seeds: accuracy "
                 f"{np.mean(accuracy[K]):.1%} (chance {1 / 7:.0%})", fontsize=10)
    fig.tight_layout()
    name = "fig11" if args.protocol == "all" else f"fig11-{args.protocol}"
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / f"{name}.png", dpi=120)
    plt.close(fig)
    confused = confusions(confusion, names)
    write_json(args.out / f"{name}.json", {
        "repetitions": reps, "seed": args.seed, "protocol": args.protocol, "k": K,
        "channels": list(channels), "classes": names,
        "samples_per_class": np.bincount(y, minlength=len(names)).tolist(),
        "accuracy": accuracy[K][0], "accuracy_over_10_seeds": accuracy[K],
        "accuracy_by_k": {str(k): {"seed": v[0], "min": min(v), "mean": float(np.mean(v)),
                                   "max": max(v), "over_10_seeds": v}
                          for k, v in accuracy.items()},
        "per_class_accuracy": dict(zip(names, np.diag(share).round(4).tolist(), strict=True)),
        "confusion_seeds": SEEDS, "most_confused": confused, "confusion": confusion.tolist()})
    counts = np.bincount(y, minlength=len(names)).tolist()
    print(f"fig11: {args.protocol} windows ({', '.join(map(str, counts))} per class), "
          f"confusion at k = {K} summed over {SEEDS} seeds (rows true, columns predicted):")
    width = max(len(n) for n in names)
    print(" " * width + " " + " ".join(f"{j + 1:>5d}" for j in range(len(names))))
    for i, row in enumerate(confusion):
        print(f"{names[i]:>{width}s} " + " ".join(f"{v:5d}" for v in row) + f"   ({i + 1})")
    for c in confused:
        print(f"fig11: confused: {c['true']} as {c['predicted']}: {c['count']} "
              f"({c['share_of_true']:.0%} of {c['true']})")
    for k, v in accuracy.items():
        print(f"fig11: k = {k}: accuracy {v[0]:.3f} (10 seeds: min {min(v):.3f}, mean "
              f"{np.mean(v):.3f}, max {max(v):.3f})")
    print(f"fig11: wrote {args.out / (name + '.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
