"""``tactile-rl reproduce fig6``: mean MEMS spectra per movement and surface (Fig. 6).

The spectra (dB, the three automatically chosen channels, averaged over channels and
repetitions) of the scripted free, tap and slide movements on each surface. For each slide it
also locates the texture line: the bin above 9 Hz where the slide's mean spectrum rises most
above the tap's on the same surface (both carry the low-frequency pressure change; only the
slide carries texture), refined by a parabola through its neighbours. A line counts as a peak
when it rises ``PEAK_DB`` above the median rise over 9-150 Hz. The JSON puts each peak beside
the paper's and beside speed / period at the sliding speed measured at the MEMS array.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
import torch
from envs.finger.scripted import MOVEMENTS
from envs.finger.surfaces import SURFACES
from trainers.experiments.finger_data import (
    PAPER_PEAKS_HZ,
    add_common_arguments,
    choose_channels,
    frequencies_hz,
    movement_spectra,
    record_all,
    repetitions_of,
    write_json,
)

PEAK_DB = 3.0
"""How far above the median slide-over-tap rise a line must stand to count as a peak."""
BAND_HZ = (9.0, 150.0)


def texture_peak(slide_db: np.ndarray, tap_db: np.ndarray, freqs: np.ndarray
                 ) -> tuple[float, float]:
    """``(frequency_hz, prominence_db)`` of the slide's strongest rise over the tap."""
    rise = slide_db - tap_db
    band = np.flatnonzero((freqs >= BAND_HZ[0]) & (freqs <= BAND_HZ[1]))
    i = int(band[np.argmax(rise[band])])
    offset = 0.0
    if 0 < i < len(rise) - 1:
        a, b, c = rise[i - 1], rise[i], rise[i + 1]
        denominator = a - 2 * b + c
        offset = float(0.5 * (a - c) / denominator) if denominator < 0 else 0.0
    step = float(freqs[1] - freqs[0])
    return float(freqs[i] + offset * step), float(rise[i] - np.median(rise[band]))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    torch.set_num_threads(1)  # tiny tensors: extra threads only contend
    reps = repetitions_of(args)
    recordings = record_all(reps, args.seed, None if args.no_cache else args.cache)
    channels = choose_channels(recordings)
    freqs = frequencies_hz()
    means: dict[str, dict[str, list[float]]] = {m: {} for m in MOVEMENTS}
    peaks = {}
    for name, recording in recordings.items():
        spectra, labels = movement_spectra(recording, channels)  # [M, ch, F] dB
        for i, movement in enumerate(MOVEMENTS):
            means[movement][name] = spectra[labels == i].mean((0, 1)).tolist()
        slide = labels[labels >= 0] == 2
        speed = float(np.median(recording.summary["sensor_speed_mm_s"][slide]))
        peak_hz, prominence = texture_peak(np.array(means["slide"][name]),
                                           np.array(means["tap"][name]), freqs)
        expected = speed / SURFACES[name].period_um * 1e3
        paper = PAPER_PEAKS_HZ[name]
        has_peak = prominence >= PEAK_DB
        peaks[name] = {
            "sensor_speed_mm_s": speed, "peak_hz": peak_hz if has_peak else None,
            "strongest_rise_hz": peak_hz, "prominence_db": prominence,
            "speed_over_period_hz": expected if SURFACES[name].kind != "random" else None,
            "paper_peak_hz": paper,
            "relative_to_paper": (peak_hz / paper - 1.0) if (paper and has_peak) else None}
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    for ax, movement in zip(axes, MOVEMENTS, strict=True):
        for name, spectrum in means[movement].items():
            ax.plot(freqs, spectrum, label=name.replace("_", " "), lw=1.2)
        ax.set_title(movement)
        ax.set_xlabel("frequency (Hz)")
        ax.set_xlim(0, freqs[-1])
    axes[0].set_ylabel("mean amplitude (dB re 1 mV)")
    axes[2].legend(fontsize=8)
    fig.suptitle(f"Mean MEMS spectra, {reps} scripted repetitions, channels {channels}")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "fig6.png", dpi=120)
    plt.close(fig)
    write_json(args.out / "fig6.json", {
        "repetitions": reps, "seed": args.seed, "channels": list(channels),
        "frequencies_hz": freqs.tolist(), "mean_spectra_db": means, "slide_peaks": peaks})
    for name, p in peaks.items():
        shown = "none" if p["peak_hz"] is None else f"{p['peak_hz']:.1f} Hz"
        print(f"fig6: {name}: slide at {p['sensor_speed_mm_s']:.1f} mm/s, peak {shown} "
              f"(paper {p['paper_peak_hz']}), prominence {p['prominence_db']:.1f} dB")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
