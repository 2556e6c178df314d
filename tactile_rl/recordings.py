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
channels; their lengths may differ (each is cut into windows of its own).

Checked as they are read, each refusal a ``ValueError`` naming the file:

- every value is a finite number: the first NaN or infinity is named by its line (CSV) or
  its sample (NPZ, 0-based) and channel; nothing is dropped or filled in silently (a gap
  in a recording is the recording's to mend, a cleaning rule here would hide it);
- a channel is not empty: :func:`check_channels` refuses a channel used that holds the same
  value in every sample of a recording (a sensor not connected), naming both;
- the sampling rate, where a file states it (an NPZ's ``sample_rate_hz``, a CSV comment
  ``# sample_rate_hz=...``), is the one given (:func:`check_rates`): recordings at mixed
  rates are refused, not cut into windows of different lengths in time;
- a labels file names only recordings that exist: the unmatched entries are listed.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tactile_rl.atomic import atomic_path
from tactile_rl.config import check_positive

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
    sample_rate_hz: float | None = None
    """The sampling rate the file states, or None."""


def is_number(text: str) -> bool:
    """Whether ``text`` reads as a float (a CSV cell, a command-line value)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


RATE_KEY = "sample_rate_hz"
"""The name under which a file states its sampling rate (an NPZ array, a CSV comment)."""


def read_csv_signal(path: Path) -> tuple[NDArray[np.float64], list[str] | None]:
    """``([samples, channels], header names or None)`` of a CSV recording."""
    return read_csv_recording(path)[:2]


def read_csv_recording(path: Path
                       ) -> tuple[NDArray[np.float64], list[str] | None, float | None]:
    """``([samples, channels], header names or None, stated rate or None)`` of a CSV
    recording; a non-finite value is refused with its line number."""
    rows: list[list[float]] = []
    header = None
    rate = None
    with path.open(newline="") as handle:
        for line_number, row in enumerate(csv.reader(handle), start=1):
            cells = [cell.strip() for cell in row]
            if cells and cells[0].startswith("#"):
                key, equals, value = ",".join(cells).lstrip("#").strip().partition("=")
                if equals and key.strip() == RATE_KEY:
                    rate = stated_rate(path, value.strip(), f"line {line_number}")
                continue
            if not cells or cells == [""]:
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
            bad = next((c for c, v in enumerate(rows[-1]) if not math.isfinite(v)), None)
            if bad is not None:
                raise ValueError(f"{path}: line {line_number}, column {bad}: "
                                 f"{cells[bad]!r} is not a finite number (recordings must "
                                 f"hold no NaN or infinity)")
    if not rows:
        raise ValueError(f"{path}: holds no samples")
    return np.asarray(rows, dtype=np.float64), header, rate


def stated_rate(path: Path, text: str, where: str) -> float:
    """A sampling rate a file states, checked."""
    try:
        rate = float(text)
    except ValueError:
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"{path}: {where}: {RATE_KEY} must be a positive number of Hz, got "
                         f"{text!r}")
    return rate


def read_npz_signal(path: Path) -> NDArray[np.float64]:
    """``[samples, channels]`` of an NPZ recording (its ``signal`` or its only array)."""
    return read_npz_recording(path)[0]


def read_npz_recording(path: Path) -> tuple[NDArray[np.float64], float | None]:
    """``([samples, channels], stated rate or None)`` of an NPZ recording (its ``signal``,
    or its only array besides ``sample_rate_hz``); a non-finite value is refused with its
    sample and channel."""
    try:
        archive = np.load(path)
    except (OSError, ValueError, EOFError) as error:
        raise ValueError(f"{path}: not a readable .npz archive ({error})") from None
    with archive:
        names = [n for n in archive.files if n != RATE_KEY]
        if "signal" in names:
            signal = archive["signal"]
        elif len(names) == 1:
            signal = archive[names[0]]
        else:
            raise ValueError(f"{path}: an .npz recording needs an array named 'signal' (or "
                             f"exactly one array); it has {', '.join(names) or 'none'}")
        rate = (stated_rate(path, str(archive[RATE_KEY].item()), RATE_KEY)
                if RATE_KEY in archive.files else None)
    try:
        signal = np.asarray(signal, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: the signal is not numbers (dtype {signal.dtype})") from None
    if signal.ndim == 1:
        signal = signal[:, None]
    if signal.ndim != 2 or signal.shape[0] == 0:
        raise ValueError(f"{path}: the signal must be [samples, channels], got shape "
                         f"{list(signal.shape)}")
    finite = np.isfinite(signal)
    if not finite.all():
        sample, channel = (int(i) for i in np.argwhere(~finite)[0])
        raise ValueError(f"{path}: sample {sample} (0-based), channel {channel}: "
                         f"{signal[sample, channel]} is not a finite number (recordings must "
                         f"hold no NaN or infinity)")
    return signal, rate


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
            signal, _, rate = read_csv_recording(path)
        else:
            signal, rate = read_npz_recording(path)
        if given is not None:
            if name not in given:
                raise ValueError(f"--labels {labels_file}: no label for recording {name!r}")
            label: str | None = given[name]
        else:
            label = relative.parts[0] if len(relative.parts) > 1 else None
        recordings.append(RecordingFile(name, signal, label, rate))
    if given is not None:
        unmatched = sorted(set(given) - {r.name for r in recordings})
        if unmatched:
            shown = ", ".join(unmatched[:10]) + (", ..." if len(unmatched) > 10 else "")
            raise ValueError(f"--labels {labels_file}: {len(unmatched)} of its entries "
                             f"name no recording in {folder}: {shown}")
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


def check_rates(recordings: list[RecordingFile], sample_rate_hz: float, option: str) -> None:
    """Refuse a recording whose file states a sampling rate other than ``sample_rate_hz``
    (the value of ``option``): windows of one length in samples would be of different
    lengths in time."""
    for recording in recordings:
        rate = recording.sample_rate_hz
        if rate is not None and not math.isclose(rate, sample_rate_hz, rel_tol=1e-9):
            raise ValueError(f"{option} {sample_rate_hz:g}: recording {recording.name} states "
                             f"{RATE_KEY}={rate:g}; recordings at another rate must be "
                             f"resampled or clustered apart")


def check_channels(recordings: list[RecordingFile], channels: list[int]) -> None:
    """Refuse a recording whose channel among ``channels`` is empty: the same value in every
    sample (a sensor not connected; its spectrum would be nothing but the floor)."""
    for recording in recordings:
        signal = recording.signal
        for channel in channels:
            column = signal[:, channel]
            if signal.shape[0] > 1 and bool(np.all(column == column[0])):
                raise ValueError(f"--channels: recording {recording.name}'s channel {channel} "
                                 f"is empty (it holds {column[0]:g} in all {len(column)} "
                                 f"samples); leave the channel out of --channels")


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
    check_positive("--window-s", window_s)
    check_positive("--sample-rate", sample_rate_hz)
    return max(1, round(window_s * sample_rate_hz))
