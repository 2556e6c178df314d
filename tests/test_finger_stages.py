"""The finger's stage record: a short scripted episode hashed stage by stage.

What it promises, at two levels:

- on a machine of the record's platform (CPU model, numpy, scipy, torch, MuJoCo versions:
  ``platform`` in the record), every stage's hash of every window is the record's: a change
  of code that alters what a stage computes fails here, at that stage;
- on any other machine only a tolerance: each stage's sums agree with the record's to
  ``CROSS_MACHINE_RTOL`` (float rounding may differ across CPUs, docs/pretrained.md).
"""

from __future__ import annotations

import dataclasses

import pytest

from tactile_rl.trainers.experiments import finger_stages
from tactile_rl.trainers.experiments.finger_stages import (
    RECORD,
    STAGES,
    beyond_tolerance,
    entry_of_this_platform,
    first_difference,
    make_record,
    read_record,
)
from tactile_rl.transforms.spectrum import SpectrumConfig


@pytest.fixture(scope="module")
def here() -> dict:
    return make_record()


def test_the_record_is_tracked_and_describes_the_episode():
    entries = read_record(RECORD)
    assert entries
    windows = 1 + len(finger_stages.SCRIPT)  # the reset's positioning, then one per primitive
    for entry in entries:
        assert list(entry["stages"]) == list(STAGES)
        for name in ("physics", "mechanics", "decimated", "mems"):
            assert len(entry["stages"][name]["windows"]) == windows
        assert len(entry["stages"]["spectrum"]["windows"]) == windows + 1  # positioning: 2


def test_every_stage_matches_the_record(here):
    entries = read_record(RECORD)
    own = entry_of_this_platform(entries)
    if own is not None:
        assert first_difference(own, here) is None  # bits, on a platform of the record
    else:  # another CPU or other library versions: a tolerance
        assert beyond_tolerance(entries[0], here) is None


def test_a_changed_stage_is_named_first_and_earlier_stages_still_match(here, monkeypatch):
    # A notch of Q 29 instead of 30: the filter changes, the physics and the sensor do not.
    def narrower(**kwargs):
        return dataclasses.replace(SpectrumConfig(**kwargs), notch_q=29.0)

    monkeypatch.setattr(finger_stages, "SpectrumConfig", narrower)
    changed = make_record()
    where = first_difference(here, changed)
    assert where is not None and where.startswith("filtered, window 0")
    for name in ("physics", "mechanics", "decimated", "mems"):
        assert changed["stages"][name] == here["stages"][name]
    assert changed["stages"]["spectrum"]["windows"] != here["stages"]["spectrum"]["windows"]
    # The cross-machine level sees it too: the change is far beyond rounding.
    assert beyond_tolerance(here, changed).startswith("filtered")
    assert beyond_tolerance(here, here) is None


def test_the_hash_sees_one_ulp_and_the_dtype():
    import numpy as np

    a = np.linspace(0.0, 1.0, 7)
    b = a.copy()
    b[3] = np.nextafter(b[3], 2.0)
    assert finger_stages.array_hash(a) != finger_stages.array_hash(b)
    assert finger_stages.array_hash(a) != finger_stages.array_hash(a.astype(np.float32))
    assert finger_stages.array_hash(a) == finger_stages.array_hash(a.copy())
