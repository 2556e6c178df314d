"""Shared by the finger figures (6, 7, 11): scripted recordings, spectra, k-means accuracy.

The recordings come from :func:`tactile_rl.envs.finger.scripted.record_scripted` (cached under
the user's cache folder, :func:`tactile_rl.trainers.locations.recordings_cache`, unless
``--no-cache``). Channels are chosen
automatically by :func:`tactile_rl.transforms.channel_selection.select_channels` from the
recordings themselves (contact = tap and slide windows, no contact = free windows), the
paper's "three best performing channels". Spectra come from ``SpectrumTransform`` run over each
recording's whole stream (so its 0.5 Hz high-pass sees the stream as on the platform), in dB:
k-means on amplitude spectra is dominated by the few low-frequency bins of the pressure
change and separated surfaces poorly (measured: 45-51% on the 7 classes of Figure 11).

k-means here is Lloyd's algorithm with k-means++ starts, the best of ``n_init`` restarts by
inertia, with a seeded numpy generator. (The signal branch's ``KMeansAbstractor`` was not
yet committed when this was written; it clusters online per episode, while the figures need
one batch clustering of a fixed data set.)
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tactile_rl.abstractors.lloyd import fit_from_scratch
from tactile_rl.envs.finger.scripted import MOVEMENTS, Recording, record_scripted
from tactile_rl.envs.finger.surfaces import SURFACES
from tactile_rl.transforms.channel_selection import select_channels
from tactile_rl.transforms.spectrum import SpectrumConfig, SpectrumTransform

PAPER_PEAKS_HZ: dict[str, float | None] = {
    "grating320": 55.0, "grating480": 30.0, "paper": None,
    "fine_textile": 25.0, "coarse_textile": 12.0}
"""The slide peaks the paper reports (section 3.2.1); paper: no peak."""


def repetitions_of(args: argparse.Namespace) -> int:
    reps = 4 if args.quick else int(args.repetitions)
    if reps < 1:
        raise ValueError(f"--repetitions must be >= 1, got {reps}")
    return reps


def record_all(repetitions: int, seed: int, cache: Path | None) -> dict[str, Recording]:
    """The scripted recordings of every surface."""
    return {name: record_scripted(name, repetitions, seed=seed, cache_dir=cache)
            for name in SURFACES}


def _joined(recording: Recording, labels: Sequence[int]) -> torch.Tensor:
    windows = recording.mems[np.isin(recording.label, labels)]
    return torch.from_numpy(np.concatenate(list(windows), axis=1)).to(torch.float64)


def choose_channels(recordings: dict[str, Recording], n: int = 3) -> tuple[int, ...]:
    """The ``n`` best channels by contact-band SNR over all recordings."""
    contact = torch.cat([_joined(r, [1, 2]) for r in recordings.values()], dim=1)
    free = torch.cat([_joined(r, [0]) for r in recordings.values()], dim=1)
    return select_channels(contact, free, num_selected=n)


def movement_spectra(recording: Recording, channels: tuple[int, ...], log: bool = True
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Spectra of the movement windows: ``([M, channels, 63], labels [M])``."""
    transform = SpectrumTransform(SpectrumConfig(channels=channels, log=log))
    spectra = torch.stack([transform.spectrum(torch.from_numpy(w)) for w in recording.mems])
    keep = recording.label >= 0
    return spectra[torch.from_numpy(keep)].numpy(), recording.label[keep]


def frequencies_hz() -> np.ndarray:
    return SpectrumConfig().frequencies_hz().numpy()


def kmeans(x: np.ndarray, k: int, seed: int = 0, n_init: int = 10, max_iter: int = 200
           ) -> np.ndarray:
    """Cluster labels of the rows of ``x`` [n, d]: the best of ``n_init`` k-means++ runs of
    the abstractors' own Lloyd (``tactile_rl.abstractors.lloyd.fit_from_scratch``)."""
    if not 1 <= k <= len(x):
        raise ValueError(f"k must be in [1, {len(x)}], got {k}")
    data = torch.as_tensor(np.asarray(x, dtype=np.float64))
    generator = torch.Generator().manual_seed(seed)
    return fit_from_scratch(data, k, generator, n_init=n_init, max_iter=max_iter).labels.numpy()


def majority_prediction(clusters: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Each sample's predicted class: the majority true class of its cluster."""
    prediction = np.empty_like(truth)
    for c in np.unique(clusters):
        members = clusters == c
        prediction[members] = np.bincount(truth[members]).argmax()
    return prediction


def export_movements(recordings: dict[str, Recording], folder: Path, suffix: str = ".csv"
                     ) -> int:
    """Write every scripted movement window as its own recording file, for ``tactile-rl
    cluster``: ``folder/<movement>/<surface>-r<repetition>.csv`` (or ``.npz``), the
    ``[125 samples, 16 channels]`` MEMS window (mV, float32 values, at 380 Hz). Returns the
    number of files written."""
    from tactile_rl.recordings import write_recording

    written = 0
    for surface, recording in recordings.items():
        for index in recording.movement_windows:
            movement = MOVEMENTS[int(recording.label[index])]
            path = folder / movement / f"{surface}-r{int(recording.repetition[index]):03d}{suffix}"
            write_recording(path, recording.mems[index].T,
                            names=[f"mems{c}" for c in range(recording.mems.shape[1])])
            written += 1
    return written


def write_json(path: Path, payload: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2))


__all__ = ["MOVEMENTS", "PAPER_PEAKS_HZ", "choose_channels", "export_movements", "frequencies_hz",
           "kmeans", "majority_prediction", "movement_spectra", "record_all", "repetitions_of",
           "write_json"]
