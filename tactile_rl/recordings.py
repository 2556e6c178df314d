"""Folders of tactile recordings on disk: the layout ``tactile-rl cluster`` reads.

One file per recording, ``.csv`` or ``.npz``, holding ``[samples, channels]`` (one row per
sample in time order, one column per channel, in the sensor's units):

- ``.csv``: comma-separated numbers, one line per sample; a first line that is not all
  numbers is a header (its names are kept as the channel names); ``#`` lines are comments.
- ``.npz``: the array ``signal`` ``[samples, channels]`` (or the archive's only array); a
  1-D array is one channel.

Recordings sit in the folder itself or one level down. Their labels (optional) come from a
labels file (``recording,label`` lines, the recording named by its path relative to the
folder, with or without the suffix) or, without one, from the sub-folder names
(``DIR/tap/r01.csv`` is a ``tap``). All recordings of a folder must have the same number of
channels; their lengths may differ.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tactile_rl.atomic import atomic_path

SUFFIXES = (".csv", ".npz")
"""The recording formats read."""


@dataclass(frozen=True)
class RecordingFile:
    """One recording read from disk."""

    name: str
    """Its path relative to the folder, without the suffix (``tap/r01``)."""
    signal: NDArray[np.float64]
    """``[samples, channels]``."""
    label: str | None
    """Its label, or None when the folder has none."""


def is_number(text: str) -> bool:
    """Whether ``text`` reads as a float (a CSV cell, a command-line value)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_csv_signal(path: Path) -> tuple[NDArray[np.float64], list[str] | None]:
    """``([samples, channels], header names or None)`` of a CSV recording."""
    rows: list[list[float]] = []
    header = None
    with path.open(newline="") as handle:
        for line_number, row in enumerate(csv.reader(handle), start=1):
            cells = [cell.strip() for cell in row]
            if not cells or cells == [""] or cells[0].startswith("#"):
                continue
            if not rows and header is None and not all(is_number(c) for c in cells):
                header = cells
                continue
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                raise ValueError(f"{path}: line {line_number} is not all numbers: "
                                 f"{','.join(cells)[:60]!r}") from None
            if len(rows[-1]) != len(rows[0]):
                raise ValueError(f"{path}: line {line_number} has {len(rows[-1])} columns, "
                                 f"the first sample {len(rows[0])}")
    if not rows:
        raise ValueError(f"{path}: holds no samples")
    return np.asarray(rows, dtype=np.float64), header


def read_npz_signal(path: Path) -> NDArray[np.float64]:
    """``[samples, channels]`` of an NPZ recording (its ``signal`` or its only array)."""
    with np.load(path) as archive:
        names = list(archive.keys())
        if "signal" in names:
            signal = archive["signal"]
        elif len(names) == 1:
            signal = archive[names[0]]
        else:
            raise ValueError(f"{path}: an .npz recording needs an array named 'signal' (or "
                             f"exactly one array); it has {', '.join(names) or 'none'}")
    signal = np.asarray(signal, dtype=np.float64)
    if signal.ndim == 1:
        signal = signal[:, None]
    if signal.ndim != 2 or signal.shape[0] == 0:
        raise ValueError(f"{path}: the signal must be [samples, channels], got shape "
                         f"{list(signal.shape)}")
    return signal


def read_labels(path: Path) -> dict[str, str]:
    """``recording name -> label`` from a labels file (``recording,label`` lines; a first
    line ``recording,label`` is a header)."""
    labels: dict[str, str] = {}
    with path.open(newline="") as handle:
        for line_number, row in enumerate(csv.reader(handle), start=1):
            cells = [cell.strip() for cell in row]
            if not cells or cells == [""] or cells[0].startswith("#"):
                continue
            if len(cells) != 2:
                raise ValueError(f"--labels {path}: line {line_number} must be "
                                 f"'recording,label', got {','.join(cells)!r}")
            if line_number == 1 and [c.lower() for c in cells] == ["recording", "label"]:
                continue
            name = cells[0]
            for suffix in SUFFIXES:
                name = name.removesuffix(suffix)
            labels[name] = cells[1]
    if not labels:
        raise ValueError(f"--labels {path}: holds no 'recording,label' lines")
    return labels


def read_folder(folder: Path, labels_file: Path | None = None) -> list[RecordingFile]:
    """Every recording in ``folder`` (and its sub-folders, one level), sorted by name.

    Raises:
        ValueError: no recordings, differing channel counts, or a recording the labels file
            does not name (the message names the file).
    """
    if not folder.is_dir():
        raise ValueError(f"--recordings {folder}: no such folder")
    paths = sorted(p for p in [*folder.glob("*"), *folder.glob("*/*")]
                   if p.is_file() and p.suffix.lower() in SUFFIXES)
    if not paths:
        raise ValueError(f"--recordings {folder}: no .csv or .npz recordings in it or in its "
                         f"sub-folders")
    given = None if labels_file is None else read_labels(labels_file)
    recordings = []
    for path in paths:
        relative = path.relative_to(folder)
        name = relative.with_suffix("").as_posix()
        if path.suffix.lower() == ".csv":
            signal, _ = read_csv_signal(path)
        else:
            signal = read_npz_signal(path)
        if given is not None:
            if name not in given:
                raise ValueError(f"--labels {labels_file}: no label for recording {name!r}")
            label: str | None = given[name]
        else:
            label = relative.parts[0] if len(relative.parts) > 1 else None
        recordings.append(RecordingFile(name, signal, label))
    widths = {r.signal.shape[1] for r in recordings}
    if len(widths) > 1:
        counts = {r.name: r.signal.shape[1] for r in recordings}
        raise ValueError(f"--recordings {folder}: recordings have different channel counts "
                         f"{sorted(widths)} (e.g. {dict(list(counts.items())[:3])})")
    if given is None and any(r.label is None for r in recordings) and any(
            r.label is not None for r in recordings):
        loose = next(r.name for r in recordings if r.label is None)
        raise ValueError(f"--recordings {folder}: {loose!r} is not in a label sub-folder while "
                         f"others are; move it, or give --labels")
    return recordings


def write_recording(path: Path, signal: NDArray[np.floating], names: list[str] | None = None
                    ) -> None:
    """Write ``signal`` ``[samples, channels]`` as a recording (``.csv`` or ``.npz`` by
    ``path``'s suffix), atomically. CSV values keep 9 significant digits, enough to read
    float32 samples back exactly.
    """
    signal = np.asarray(signal)
    if signal.ndim != 2:
        raise ValueError(f"a recording must be [samples, channels], got {list(signal.shape)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix not in (".npz", ".csv"):
        raise ValueError(f"{path}: a recording is .csv or .npz, not {path.suffix!r}")
    with atomic_path(path) as tmp, tmp.open("wb") as handle:
        if suffix == ".npz":
            np.savez(handle, signal=signal)
        else:
            header = "" if names is None else ",".join(names)
            np.savetxt(handle, signal, fmt="%.9g", delimiter=",", header=header, comments="")


def window_samples(window_s: float, sample_rate_hz: float) -> int:
    """Samples per window: ``round(window_s * sample_rate_hz)`` (at least 1), checked."""
    if not (math.isfinite(window_s) and window_s > 0.0):
        raise ValueError(f"--window-s must be a positive number of seconds, got {window_s!r}")
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
        raise ValueError(f"--sample-rate must be a positive number of Hz, got "
                         f"{sample_rate_hz!r}")
    return max(1, round(window_s * sample_rate_hz))
