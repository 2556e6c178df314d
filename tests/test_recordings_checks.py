"""Recordings are checked as they are read: a non-finite value is named by its file and line
(CSV) or sample and channel (NPZ), a stated sampling rate must be the one given, an empty
channel is refused, and a labels file may name only recordings that exist."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tactile_rl.recordings import (
    RecordingFile,
    check_channels,
    check_rates,
    read_csv_recording,
    read_folder,
    read_npz_recording,
    write_recording,
)


def test_a_nan_in_an_npz_is_named_by_sample_and_channel(tmp_path: Path) -> None:
    signal = np.arange(30, dtype=np.float64).reshape(10, 3)
    signal[7, 2] = np.nan
    signal[8, 0] = np.inf  # later: the first one is named
    np.savez(tmp_path / "r.npz", signal=signal)
    with pytest.raises(ValueError, match=r"r\.npz: sample 7 \(0-based\), channel 2: nan is "
                                         r"not a finite number"):
        read_npz_recording(tmp_path / "r.npz")


def test_a_csv_names_the_line_of_its_first_bad_value(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text("# a comment\na,b\n1,2\n3,-inf\nnan,4\n")
    with pytest.raises(ValueError, match=r"r\.csv: line 4, column 1: '-inf' is not a finite"):
        read_csv_recording(path)


def test_a_stated_rate_is_read_from_either_format_and_checked(tmp_path: Path) -> None:
    signal = np.ones((6, 2)) * np.arange(6)[:, None]
    np.savez(tmp_path / "a.npz", signal=signal, sample_rate_hz=np.float64(250.0))
    assert read_npz_recording(tmp_path / "a.npz")[1] == 250.0  # not taken for the signal
    write_recording(tmp_path / "b.csv", signal)
    text = (tmp_path / "b.csv").read_text()
    (tmp_path / "b.csv").write_text("# sample_rate_hz=250\n" + text)
    assert read_csv_recording(tmp_path / "b.csv")[2] == 250.0
    recordings = read_folder(tmp_path)
    assert [r.sample_rate_hz for r in recordings] == [250.0, 250.0]
    check_rates(recordings, 250.0, "--sample-rate")
    with pytest.raises(ValueError, match="--sample-rate 200: recording a states "
                                         "sample_rate_hz=250"):
        check_rates(recordings, 200.0, "--sample-rate")
    (tmp_path / "b.csv").write_text("# sample_rate_hz=fast\n" + text)
    with pytest.raises(ValueError, match="line 1: sample_rate_hz must be a positive number"):
        read_csv_recording(tmp_path / "b.csv")


def test_an_empty_channel_is_refused_only_where_it_is_used() -> None:
    signal = np.stack([np.sin(np.arange(20.0)), np.zeros(20)], axis=1)
    recording = RecordingFile("tap/r1", signal, "tap")
    check_channels([recording], [0])  # channel 1 is not used: fine
    with pytest.raises(ValueError, match=r"recording tap/r1's channel 1 is empty \(it holds 0 "
                                         r"in all 20 samples"):
        check_channels([recording], [0, 1])


def test_labels_naming_no_recording_are_listed(tmp_path: Path) -> None:
    for name in ("r1", "r2"):
        write_recording(tmp_path / "recs" / f"{name}.csv", np.arange(4.0)[:, None])
    labels = tmp_path / "labels.csv"
    labels.write_text("r1,a\nr2.csv,b\nr3,a\nold/r4,b\n")
    with pytest.raises(ValueError, match=r"2 of its entries name no recording in .*: old/r4, "
                                         r"r3$"):
        read_folder(tmp_path / "recs", labels)
    labels.write_text("r1,a\nr2.csv,b\n")
    assert [r.label for r in read_folder(tmp_path / "recs", labels)] == ["a", "b"]
