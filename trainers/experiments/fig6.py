"""``tactile-rl reproduce fig6``: mean MEMS spectra per movement and surface (Fig. 6).

The spectra (dB, the three automatically chosen channels, averaged over channels and
repetitions) of the scripted free, tap and slide movements on each surface. For each slide it
also locates the texture line: the bin in 9-150 Hz where the slide's mean spectrum, over the
free movement's on the same surface (the noise floor), stands out most from its running
median, refined by a parabola through its neighbours. A line counts as a peak when it stands
``PEAK_DB`` above that median (a broadband rise is no line). The JSON puts each peak beside
the paper's and beside speed / period at the sliding speed measured at the MEMS array.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import torch
from scipy.ndimage import median_filter

from tactile_rl.envs.finger.scripted import MOVEMENTS
from tactile_rl.envs.finger.surfaces import SURFACES
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.finger_data import (
    PAPER_PEAKS_HZ,
    choose_channels,
    export_movements,
    frequencies_hz,
    movement_spectra,
    record_all,
    repetitions_of,
    write_json,
)
from tactile_rl.trainers.options.figures import fig6_arguments as add_arguments

PEAK_DB = 6.0
"""How far above the running median of the slide-over-free rise a line must stand."""
BAND_HZ = (9.0, 150.0)
"""Where texture lines are searched for."""
LOCAL_BINS = 15
"""Width (bins, ~45 Hz) of the running median a line must stand out of."""


def texture_peak(slide_db: np.ndarray, free_db: np.ndarray, freqs: np.ndarray
                 ) -> tuple[float, float]:
    """``(frequency_hz, prominence_db)`` of the slide's most prominent line.

    The slide's rise over the free movement (the sensor's own noise floor, hum remnants and
    channel defects) is compared with its running median over ``LOCAL_BINS`` bins, so a
    broadband rise is no line.
    """
    rise = slide_db - free_db
    local = rise - median_filter(rise, size=LOCAL_BINS, mode="nearest")
    band = np.flatnonzero((freqs >= BAND_HZ[0]) & (freqs <= BAND_HZ[1]))
    i = int(band[np.argmax(local[band])])
    offset = 0.0
    if 0 < i < len(rise) - 1:
        a, b, c = rise[i - 1], rise[i], rise[i + 1]
        denominator = a - 2 * b + c
        offset = float(0.5 * (a - c) / denominator) if denominator < 0 else 0.0
    step = float(freqs[1] - freqs[0])
    return float(freqs[i] + offset * step), float(local[i])


def slide_peaks(recordings: dict[str, Any], channels: tuple[int, ...]
                ) -> tuple[dict[str, dict[str, list[float]]], dict[str, dict[str, Any]]]:
    """Mean spectra ``[movement][surface] -> [F] dB`` and each surface's slide peak."""
    freqs = frequencies_hz()
    means: dict[str, dict[str, list[float]]] = {m: {} for m in MOVEMENTS}
    peaks: dict[str, dict[str, Any]] = {}
    for name, recording in recordings.items():
        spectra, labels = movement_spectra(recording, channels)  # [M, ch, F] dB
        for i, movement in enumerate(MOVEMENTS):
            means[movement][name] = spectra[labels == i].mean((0, 1)).tolist()
        slide = labels == 2
        speed = float(np.median(recording.summary["sensor_speed_mm_s"][slide]))
        peak_hz, prominence = texture_peak(np.array(means["slide"][name]),
                                           np.array(means["free"][name]), freqs)
        paper = PAPER_PEAKS_HZ[name]
        has_peak = prominence >= PEAK_DB
        surface = SURFACES[name]
        peaks[name] = {
            "sensor_speed_mm_s": speed, "peak_hz": peak_hz if has_peak else None,
            "strongest_rise_hz": peak_hz, "prominence_db": prominence,
            "speed_over_period_hz": (speed / surface.period_um * 1e3
                                     if surface.kind != "random" else None),
            "paper_peak_hz": paper,
            "relative_to_paper": (peak_hz / paper - 1.0) if (paper and has_peak) else None}
    return means, peaks


def run(args: argparse.Namespace) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    torch.set_num_threads(1)  # tiny tensors: extra threads only contend
    reps = repetitions_of(args)
    recordings = record_all(reps, args.seed, None if args.no_cache else args.cache)
    if args.export_recordings is not None:
        written = export_movements(recordings, args.export_recordings, args.export_format)
        print(f"fig6: wrote {written} movement recordings to {args.export_recordings} (one "
              f"window each, [125, 16] at 380 Hz; tactile-rl cluster --recordings "
              f"{args.export_recordings} --sample-rate 380 --channels all --window-s 0.33 --k 3)")
    channels = choose_channels(recordings)
    freqs = frequencies_hz()
    means, peaks = slide_peaks(recordings, channels)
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
    print(f"fig6: wrote {args.out / 'fig6.png'} and fig6.json")
    for name, p in peaks.items():
        shown = "none" if p["peak_hz"] is None else f"{p['peak_hz']:.1f} Hz"
        paper = ("" if p["paper_peak_hz"] is None
                 else f" (paper {p['paper_peak_hz']} Hz)")
        print(f"fig6: {name}: slide at {p['sensor_speed_mm_s']:.1f} mm/s, peak {shown}"
              f"{paper}, prominence {p['prominence_db']:.1f} dB")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
