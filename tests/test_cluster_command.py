"""``tactile-rl cluster`` on recordings exported from the simulated finger, against the
in-process pipeline, and on a synthetic one-channel sensor with a labels file."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest
import torch

from tactile_rl.abstractors import KMeansAbstractor
from tactile_rl.abstractors.scores import adjusted_rand_index, purity
from tactile_rl.envs.finger.scripted import MOVEMENTS, record_scripted
from tactile_rl.recordings import read_folder, write_recording
from tactile_rl.trainers.cli import main
from tactile_rl.trainers.experiments.finger_data import export_movements
from tactile_rl.transforms import SpectrumTransform

CHANNELS = (8, 10, 11)


@pytest.fixture(scope="module")
def finger_recording():
    return record_scripted("coarse_textile", 4, seed=5)


def read_assignments(path):
    with path.open() as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_cluster_on_exported_finger_movements_equals_the_in_process_pipeline(
        finger_recording, tmp_path, suffix, capsys):
    folder = tmp_path / "recordings"
    written = export_movements({"coarse_textile": finger_recording}, folder, suffix)
    assert written == 12 and {p.name for p in folder.iterdir()} == set(MOVEMENTS)
    out = tmp_path / "out"
    code = main(["cluster", "--recordings", str(folder), "--sample-rate", "380", "--channels",
                 *map(str, CHANNELS), "--window-s", "0.33", "--k", "3", "--out", str(out)])
    assert code == 0
    rows = read_assignments(out / "assignments.csv")

    # In process: each movement window its own fresh stream, the agent's transform and
    # k-means, in the folder's order (movement folder, then surface-repetition).
    windows = sorted((MOVEMENTS[int(finger_recording.label[i])],
                      int(finger_recording.repetition[i]), i)
                     for i in finger_recording.movement_windows)
    transform = SpectrumTransform(channels=CHANNELS, flatten=True)
    features = []
    for _, _, index in windows:
        transform.reset_state()
        features.append(transform.spectrum(torch.from_numpy(finger_recording.mems[index])))
    x = torch.stack(features).to(torch.float64)
    abstractor = KMeansAbstractor(3, x.shape[1], buffer_size=len(x), seed=0)
    abstractor.update(x)
    expected = abstractor.predict(x).tolist()
    assert [int(r["cluster"]) for r in rows] == expected
    assert [r["label"] for r in rows] == [m for m, _, _ in windows]
    scores = json.loads((out / "scores.json").read_text())
    truth = [m for m, _, _ in windows]
    assert scores["purity"] == pytest.approx(purity(expected, truth))
    assert scores["adjusted_rand_index"] == pytest.approx(adjusted_rand_index(expected, truth))
    assert scores["n_windows"] == 12 and scores["num_features"] == 3 * 63
    assert (out / "cluster_spectra.png").stat().st_size > 0
    confusion = (out / "confusion.csv").read_text().splitlines()
    assert len(confusion) == 4 and sum(int(c) for line in confusion[1:]
                                       for c in line.split(",")[1:]) == 12
    assert "purity" in capsys.readouterr().out


def synthetic_sensor(folder, rate=2200.0, seconds=1.0, seed=0):
    """A one-channel vibration sensor (synthetic): 'rough' = a 180 Hz line, 'smooth' = a
    60 Hz line, each with an offset and white noise; 6 recordings of slightly different
    lengths per material, in one folder, named r00..r11."""
    generator = np.random.default_rng(seed)
    labels = {}
    for i in range(12):
        material, f_hz = ("rough", 180.0) if i % 2 else ("smooth", 60.0)
        n = int(seconds * rate) + 37 * i
        t_s = np.arange(n) / rate
        signal = 3.0 + np.sin(2 * np.pi * f_hz * t_s) + 0.2 * generator.normal(size=n)
        write_recording(folder / f"r{i:02d}.csv", signal[:, None], names=["vibration"])
        labels[f"r{i:02d}"] = material
    labels_file = folder.parent / "labels.csv"
    labels_file.write_text("recording,label\n" + "".join(
        f"{name}.csv,{label}\n" for name, label in labels.items()))
    return labels_file


def test_cluster_on_a_one_channel_sensor_with_a_labels_file(tmp_path):
    folder = tmp_path / "sensor"
    labels_file = synthetic_sensor(folder)
    out = tmp_path / "out"
    code = main(["cluster", "--recordings", str(folder), "--sample-rate", "2200",
                 "--channels", "all", "--window-s", "0.33", "--k", "2", "--labels",
                 str(labels_file), "--band", "3", "500", "--out", str(out)])
    assert code == 0
    scores = json.loads((out / "scores.json").read_text())
    assert scores["window_length"] == 726 and scores["num_features"] == 165  # 3.03..499.6 Hz
    assert scores["purity"] == 1.0 and scores["adjusted_rand_index"] == 1.0
    # 2200 + 37 i samples hold 3 windows of 726 each (the rest is dropped)
    assert scores["n_windows"] == 12 * 3
    assert read_folder(folder, labels_file)[1].label == "rough"


@pytest.mark.parametrize(("extra", "message"), [
    (["--channels", "3"], r"--channels \[3\]: the recordings have 1 channel"),
    (["--channels", "all", "--notch-hz", "1500"], "--notch-hz 1500 is at or above Nyquist"),
    (["--channels", "all", "--window-s", "2.0"], "fewer than one window"),
])
def test_cluster_bad_input_is_a_one_line_error(tmp_path, capsys, extra, message):
    """(The refusals of the parser, e.g. ``--k 0``, are rows of tests/test_bad_input.py.)"""
    folder = tmp_path / "sensor"
    synthetic_sensor(folder, seconds=0.5)
    args = ["cluster", "--recordings", str(folder), "--sample-rate", "2200", "--window-s",
            "0.1", "--k", "2", "--out", str(tmp_path / "out")]
    assert main(args + extra) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error:" in err
    assert re.search(message, err), err


def test_labels_file_must_name_every_recording(tmp_path):
    folder = tmp_path / "sensor"
    labels_file = synthetic_sensor(folder)
    labels_file.write_text("r00,smooth\n")
    with pytest.raises(ValueError, match="no label for recording 'r01'"):
        read_folder(folder, labels_file)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=r"no .csv or .npz recordings"):
        read_folder(tmp_path / "empty")
