"""``tactile-rl cluster``: which movements or materials does the signal pipeline separate?

Offline, before a robot explores: every recording of a folder (layout:
:mod:`tactile_rl.recordings`) is cut into windows of ``--window-s`` and streamed through the
same :class:`~tactile_rl.transforms.SpectrumTransform` the agent uses (each recording its own
stream: high-pass and notch from a fresh state, Hann, rfft, dB), and the same abstractor
(``--abstractor kmeans|autoencoder``) is fitted once on all the windows (its buffer holds
them all) and labels them. Writes, to ``--out``:

- ``assignments.csv``: recording, window, start (s), label, cluster;
- ``scores.json``: the settings, counts, times and, with labels, purity and the adjusted
  Rand index;
- ``confusion.csv`` (with labels): windows per label (rows) and cluster (columns);
- ``cluster_spectra.png``: each cluster's mean spectrum, per channel kept.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from tactile_rl.atomic import atomic_path, write_text_atomically
from tactile_rl.trainers.options.output_folder import check_output_folder
from tactile_rl.trainers.options.values import (
    integer_at_least,
    non_negative_number,
    positive_number,
)

DEFAULT_OUT = Path("cluster-out")
MAINS_HZ = 50.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recordings", type=Path, required=True, metavar="DIR",
                        help="folder of .csv/.npz recordings, [samples, channels] each "
                             "(sub-folders name the labels)")
    parser.add_argument("--sample-rate", type=positive_number, required=True, metavar="HZ",
                        help="the recordings' sampling rate (Hz)")
    parser.add_argument("--channels", nargs="+", required=True, metavar="C",
                        help="the channel columns to use (0-based), or 'all'")
    parser.add_argument("--window-s", type=positive_number, required=True, metavar="S",
                        help="window length (s): round(S x rate) samples per window")
    parser.add_argument("--k", type=integer_at_least(1), required=True, metavar="K",
                        help="clusters")
    parser.add_argument("--labels", type=Path, default=None, metavar="FILE",
                        help="'recording,label' lines (default: the sub-folder names)")
    parser.add_argument("--abstractor", default="kmeans", choices=("kmeans", "autoencoder"))
    parser.add_argument("--band", type=non_negative_number, nargs=2, default=None,
                        metavar=("LOW", "HIGH"),
                        help="keep the bins in [LOW, HIGH] Hz, both ends included (default: "
                             "0 Hz to Nyquist)")
    parser.add_argument("--bins-per-band", type=integer_at_least(1), default=1, metavar="N",
                        help="average N neighbouring bins into one feature (default 1)")
    parser.add_argument("--amplitude", action="store_true",
                        help="cluster amplitude spectra instead of dB")
    parser.add_argument("--standardize", choices=("on", "off"), default=None,
                        help="z-score the features with the buffer's statistics (default: "
                             "off for kmeans, on for autoencoder)")
    parser.add_argument("--highpass-hz", type=non_negative_number, default=0.5,
                        help="high-pass cut-off (Hz; 0 for none; default 0.5)")
    parser.add_argument("--notch-hz", type=non_negative_number, default=None,
                        help=f"mains notch (Hz; 0 for none; default {MAINS_HZ:g} when below "
                             f"Nyquist, else none)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help=f"folder for the results (default {DEFAULT_OUT})")


def check_arguments(args: argparse.Namespace) -> None:
    """The checks that need more than one value (run when the command line has parsed)."""
    if args.band is not None and not args.band[0] < args.band[1]:
        raise ValueError(f"--band {args.band[0]:g} {args.band[1]:g}: LOW must be below HIGH")
    if args.channels != ["all"] and not all(c.isdigit() for c in args.channels):
        raise ValueError(f"--channels must be 0-based column numbers or 'all', got "
                         f"{' '.join(args.channels)}")


def spectrum_options(args: argparse.Namespace, num_channels: int, window_length: int
                     ) -> dict[str, Any]:
    """The ``SpectrumTransform`` options the arguments ask for."""
    if args.channels == ["all"]:
        channels = None
    else:
        try:
            channels = tuple(int(c) for c in args.channels)
        except ValueError:
            raise ValueError(f"--channels must be 0-based column numbers or 'all', got "
                             f"{' '.join(args.channels)}") from None
        bad = [c for c in channels if not 0 <= c < num_channels]
        if bad:
            raise ValueError(f"--channels {bad}: the recordings have {num_channels} channel "
                             f"columns, 0..{num_channels - 1}")
    nyquist = args.sample_rate / 2.0
    if args.notch_hz is None:
        notch = MAINS_HZ if nyquist > MAINS_HZ else None
    else:
        notch = args.notch_hz or None
    if notch is not None and notch >= nyquist:
        raise ValueError(f"--notch-hz {notch:g} is at or above Nyquist ({nyquist:g} Hz at "
                         f"--sample-rate {args.sample_rate:g}); use --notch-hz 0")
    if args.highpass_hz and not 0.0 < args.highpass_hz < nyquist:
        raise ValueError(f"--highpass-hz must be in (0, {nyquist:g}) or 0, got "
                         f"{args.highpass_hz:g}")
    return {"sample_rate_hz": args.sample_rate, "window_length": window_length,
            "num_channels": num_channels, "channels": channels,
            "highpass_hz": args.highpass_hz or None, "notch_hz": notch,
            "band_hz": None if args.band is None else tuple(args.band),
            "bins_per_band": args.bins_per_band, "log": not args.amplitude, "flatten": True}


def run(args: argparse.Namespace) -> int:
    check_output_folder(args.out, "--out")  # before anything loads
    import json
    import time

    import numpy as np

    from tactile_rl.recordings import check_channels, check_rates, read_folder, window_samples

    window_length = window_samples(args.window_s, args.sample_rate)
    start = time.perf_counter()
    recordings = read_folder(args.recordings, args.labels)  # every value checked
    check_rates(recordings, args.sample_rate, "--sample-rate")
    num_channels = recordings[0].signal.shape[1]
    options = spectrum_options(args, num_channels, window_length)
    check_channels(recordings, list(options["channels"] or range(num_channels)))
    for recording in recordings:
        if recording.signal.shape[0] < window_length:
            raise ValueError(f"--recordings: {recording.name} has {recording.signal.shape[0]} "
                             f"samples, fewer than one window of {window_length}")

    import torch  # the recordings are sound: now the libraries

    from tactile_rl.abstractors import make_abstractor
    from tactile_rl.abstractors.scores import adjusted_rand_index, confusion, purity
    from tactile_rl.transforms import SpectrumTransform

    transform = SpectrumTransform(**options)
    print(f"cluster: {len(recordings)} recordings, {num_channels} channels, windows of "
          f"{window_length} samples ({window_length / args.sample_rate:.3f} s at "
          f"{args.sample_rate:g} Hz), {transform.num_features} features "
          f"({'dB' if transform.config.log else 'amplitude'}, {transform.num_bins} per channel "
          f"from {transform.config.frequencies_hz()[0]:.1f} to "
          f"{transform.config.frequencies_hz()[-1]:.1f} Hz)", flush=True)
    features, rows = [], []
    for recording in recordings:
        spectra = transform.recording_spectra(torch.from_numpy(recording.signal.T.copy()))
        features.append(spectra.to(torch.float64))
        rows += [(recording.name, w, w * window_length / args.sample_rate, recording.label)
                 for w in range(spectra.shape[0])]
    x = torch.cat(features)  # [N, D]
    feature_s = time.perf_counter() - start
    if x.shape[0] < args.k:
        raise ValueError(f"--k {args.k} is more than the {x.shape[0]} windows")
    standardize = (args.standardize == "on" if args.standardize is not None
                   else args.abstractor == "autoencoder")
    abstractor = make_abstractor(args.abstractor, args.k, num_features=x.shape[1],
                                 buffer_size=x.shape[0], seed=args.seed,
                                 standardize=standardize)
    print(f"cluster: {x.shape[0]} windows in {feature_s:.2f} s; fitting {args.abstractor} "
          f"(k = {args.k}, standardize {'on' if standardize else 'off'})", flush=True)
    start = time.perf_counter()
    abstractor.update(x)
    clusters = abstractor.predict(x).numpy()
    fit_s = time.perf_counter() - start

    args.out.mkdir(parents=True, exist_ok=True)
    labelled = all(r[3] is not None for r in rows)
    lines = ["recording,window,start_s,label,cluster"]
    lines += [f"{name},{window},{start_s:.6g},{label or ''},{cluster}"
              for (name, window, start_s, label), cluster in zip(rows, clusters, strict=True)]
    write_text_atomically(args.out / "assignments.csv", "\n".join(lines) + "\n")
    scores: dict[str, Any] = {
        "recordings": str(args.recordings), "n_recordings": len(recordings),
        "n_windows": int(x.shape[0]), "num_features": int(x.shape[1]),
        "window_length": window_length, "sample_rate_hz": args.sample_rate,
        "spectrum": repr(transform), "abstractor": args.abstractor, "k": args.k,
        "standardize": standardize, "seed": args.seed, "feature_s": feature_s, "fit_s": fit_s,
        "cluster_sizes": np.bincount(clusters, minlength=args.k).tolist()}
    if labelled:
        truth = np.array([r[3] for r in rows])
        table, label_values, cluster_values = confusion(clusters, truth)
        scores.update(purity=purity(clusters, truth), adjusted_rand_index=adjusted_rand_index(
            clusters, truth), labels=label_values)
        lines = ["label," + ",".join(f"cluster {c}" for c in cluster_values)]
        lines += [f"{label}," + ",".join(str(int(c)) for c in counts)
                  for label, counts in zip(label_values, table, strict=True)]
        write_text_atomically(args.out / "confusion.csv", "\n".join(lines) + "\n")
        width = max(len(str(v)) for v in label_values)
        print("cluster: windows per label (rows) and cluster (columns)")
        print(" " * width + " " + " ".join(f"{c:>5}" for c in cluster_values))
        for label, counts in zip(label_values, table, strict=True):
            print(f"{label:>{width}} " + " ".join(f"{int(c):>5}" for c in counts))
        print(f"cluster: purity {scores['purity']:.3f}, adjusted Rand index "
              f"{scores['adjusted_rand_index']:.3f}")
    write_text_atomically(args.out / "scores.json", json.dumps(scores, indent=1) + "\n")
    plot_cluster_spectra(args.out / "cluster_spectra.png", x.numpy(), clusters, transform,
                         f"{args.recordings.name}: {args.abstractor}, k = {args.k}")
    print(f"cluster: fitted in {fit_s:.2f} s; wrote assignments.csv, scores.json"
          f"{', confusion.csv' if labelled else ''} and cluster_spectra.png to {args.out}")
    return 0


def plot_cluster_spectra(path: Path, x: Any, clusters: Any, transform: Any, title: str) -> None:
    """Each cluster's mean feature spectrum, one panel per channel kept."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    channels = transform.config.selected
    freqs = transform.config.frequencies_hz().numpy()
    k = int(clusters.max()) + 1
    spectra = x.reshape(len(x), len(channels), -1)
    shown = channels[:6]
    fig, axes = plt.subplots(1, len(shown), figsize=(3.6 * len(shown) + 1, 3.4), sharey=True,
                             squeeze=False)
    for panel, ax in enumerate(axes[0]):
        for cluster in range(k):
            members = clusters == cluster
            if members.any():
                ax.plot(freqs, spectra[members, panel].mean(0), lw=1.1,
                        label=f"cluster {cluster} ({int(members.sum())})")
        ax.set_title(f"channel {shown[panel]}")
        ax.set_xlabel("frequency (Hz)")
    axes[0][0].set_ylabel("mean dB" if transform.config.log else "mean amplitude")
    axes[0][-1].legend(fontsize=7)
    more = "" if len(channels) == len(shown) else f" (first {len(shown)} of {len(channels)})"
    fig.suptitle(title + more)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
