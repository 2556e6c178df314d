"""The finger's physics: underactuation and the contact patterns of the scripted movements."""

from __future__ import annotations

import numpy as np
import pytest

from tactile_rl.envs.finger.physics import FingerPhysics
from tactile_rl.envs.finger.scripted import MOVEMENTS, ScriptedRecorder
from tactile_rl.envs.finger.simulation import FingerConfig


def _settle(physics: FingerPhysics, mcp_rad: float, tension_n: float) -> None:
    # Curl the lifted finger at this tension first, then bring the MCP to its angle.
    physics.reset_pose((-0.3, 0.0, 0.0))
    physics.ramp(-0.3, tension_n, 600)
    physics.ramp(mcp_rad, tension_n, 600)
    physics.ramp(mcp_rad, tension_n, 600)


def test_same_pdip_encoder_gives_different_pip_dip_angles_with_and_without_contact():
    physics = FingerPhysics()
    # Free (MCP -0.3 rad: the finger is lifted): tendon length -> PIP, DIP.
    free = []
    for tension in np.linspace(0.0, 6.0, 13):
        _settle(physics, -0.3, float(tension))
        assert physics.ramp(-0.3, float(tension), 3).distal_normal_n.max() == 0.0
        free.append((physics.tendon_length(), *physics.joints()[1:]))
    free_arr = np.array(sorted(free))  # by tendon length
    # In contact: the curled finger is pushed onto the surface by the MCP servo; the tip
    # catches, the PIP is pushed back to its stop and the DIP stays curled.
    _settle(physics, 0.55, 6.0)
    assert physics.ramp(0.55, 6.0, 3).distal_normal_n.min() > 0.5
    length, (pip, dip) = physics.tendon_length(), physics.joints()[1:]
    assert free_arr[0, 0] <= length <= free_arr[-1, 0]  # an encoder value free reaches too
    free_pip = np.interp(length, free_arr[:, 0], free_arr[:, 1])
    free_dip = np.interp(length, free_arr[:, 0], free_arr[:, 2])
    # Same PDIP encoder, different PIP/DIP angles: the encoder does not determine them.
    assert abs(pip - free_pip) > 0.2 and abs(dip - free_dip) > 0.5, (pip, dip, free_pip,
                                                                        free_dip)


@pytest.fixture(scope="module")
def recording():
    return ScriptedRecorder(FingerConfig(surface="grating480"), seed=3).record(4)


def _summary(recording, kind):
    movement = recording.label[recording.label >= 0] == MOVEMENTS.index(kind)
    return {k: v[movement] for k, v in recording.summary.items()}


def test_free_movement_never_touches(recording):
    s = _summary(recording, "free")
    assert np.all(s["contact_fraction"] == 0.0)
    assert np.all(s["max_normal_n"] == 0.0)


def test_tap_is_an_impact_then_release(recording):
    s = _summary(recording, "tap")
    assert np.all(s["starts_free"] == 1.0) and np.all(s["ends_free"] == 1.0)
    assert np.all((s["contact_fraction"] > 0.1) & (s["contact_fraction"] < 0.7))
    assert np.all(s["max_normal_n"] > 0.5)
    assert np.all(s["pad_distance_mm"] < 3.0)  # a tap, not a slide


def test_slide_is_sustained_pad_contact_with_tangential_speed(recording):
    s = _summary(recording, "slide")
    assert np.all(s["contact_fraction"] == 1.0)
    assert np.all(s["sensor_speed_mm_s"] > 8.0)
    assert np.all((s["pad_speed_mm_s"] > 8.0) & (s["pad_speed_mm_s"] < 30.0))
    assert np.all(s["pad_distance_mm"] > 2.5)
    assert np.all(s["mean_pad_normal_n"] > 0.3)


def test_recording_stream_shapes_and_labels(recording):
    assert recording.mems.shape[1:] == (16, 125)
    assert recording.mems.shape[0] == len(recording.label) == len(recording.repetition)
    counts = np.bincount(recording.label[recording.label >= 0])
    assert counts.tolist() == [4, 4, 4]
