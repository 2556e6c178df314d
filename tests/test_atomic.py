"""Atomic writes (tactile_rl.atomic): the old file or the whole new one, and nothing left over."""

from __future__ import annotations

import os

import numpy as np
import pytest

from tactile_rl.atomic import atomic_path, write_bytes_atomically, write_text_atomically
from tactile_rl.envs.finger.scripted import Recording
from tactile_rl.recordings import read_csv_signal, write_recording


def test_a_write_replaces_the_whole_file(tmp_path):
    path = tmp_path / "values.json"
    write_text_atomically(path, "old\n")
    write_text_atomically(path, "new ü\n")
    assert path.read_bytes() == "new ü\n".encode()
    write_bytes_atomically(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    assert [p.name for p in tmp_path.iterdir()] == ["values.json"]


def test_a_write_that_fails_midway_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text("episode\n1\n2\n")
    with pytest.raises(KeyboardInterrupt), atomic_path(path) as tmp:
        tmp.write_text("episode\n1\n")  # half the new file, then the run is killed
        raise KeyboardInterrupt
    assert path.read_text() == "episode\n1\n2\n"
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.csv"]


def test_a_failed_move_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "last.pt"
    path.write_bytes(b"old")

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(OSError, match="No space"):
        write_bytes_atomically(path, b"new")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]


def test_the_temporary_file_is_hidden_beside_the_target(tmp_path):
    path = tmp_path / "status.json"
    with atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".status.json.")
        tmp.write_text("{}")
        assert list(tmp_path.glob("*.json")) == []  # a reader listing *.json does not see it
    assert path.read_text() == "{}"


def test_the_new_file_has_the_permissions_of_a_plain_one(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    atomic = tmp_path / "atomic.txt"
    write_text_atomically(atomic, "x")
    assert atomic.stat().st_mode == plain.stat().st_mode  # not mkstemp's private 0600


def test_a_recording_that_fails_midway_keeps_the_old_one(tmp_path, monkeypatch):
    path = tmp_path / "r.csv"
    old = np.arange(6, dtype=np.float32).reshape(3, 2)
    write_recording(path, old)

    def killed(handle, *args, **kwargs):
        handle.write(b"0,1\n")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savetxt", killed)
    with pytest.raises(KeyboardInterrupt):
        write_recording(path, old + 1)
    np.testing.assert_array_equal(read_csv_signal(path)[0], old)
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]


def test_a_scripted_recording_that_fails_midway_keeps_the_old_one(tmp_path, monkeypatch):
    path = tmp_path / "paper.npz"
    recording = Recording("paper", np.ones((2, 16, 125), np.float32), np.array([0, -1]),
                          np.array([0, 0]), {"speed": np.array([1.5])})
    recording.save(path)

    def killed(handle, **arrays):
        handle.write(b"PK")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", killed)
    with pytest.raises(KeyboardInterrupt):
        recording.save(path)
    loaded = Recording.load(path)
    np.testing.assert_array_equal(loaded.mems, recording.mems)
    assert loaded.summary["speed"].tolist() == [1.5]
    assert [p.name for p in tmp_path.iterdir()] == ["paper.npz"]
