"""The MEMS sensor model: texture lines at speed / period, channel signs, imperfections."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactile_rl.envs.finger.physics import PhysicsTrace
from tactile_rl.envs.finger.scripted import MOVEMENTS, ScriptedRecorder
from tactile_rl.envs.finger.sensor import N_CHANNELS, MemsImperfections, MemsSensor
from tactile_rl.envs.finger.simulation import FingerConfig
from tactile_rl.envs.finger.surfaces import SURFACES, get_surface
from tactile_rl.transforms.spectrum import SpectrumConfig, SpectrumTransform

QUIET = MemsImperfections(hum_mv=0.0, noise_mv=0.0, drift_mv=0.0, bad_channels=(),
                          gain_spread=0.0)


def _pressing_trace(n: int, speed_mm_s: float, normal_n: float = 1.0) -> PhysicsTrace:
    """A synthetic trace: the pad pressed at normal_n, sliding along x at a constant speed."""
    dt = 1.0 / 1140.0
    x = 0.05 + speed_mm_s * 1e-3 * dt * np.arange(n)
    pos = np.stack([x, np.zeros(n), np.zeros(n)], 1)
    force = np.tile([0.3 * normal_n, 0.0, -normal_n], (n, 1))  # pad drags in +x
    axis = np.tile([1.0, 0.0, 0.0], (n, 1))
    return PhysicsTrace(pad_force_n=force, pad_pos_m=pos, distal_force_n=force,
                        mems_pos_m=pos, mems_axis=axis, mems_vel_m_s=np.zeros((n, 3)),
                        joints_rad=np.zeros((n, 3)), tendon_m=np.zeros(n),
                        tip_pos_m=pos)


@pytest.mark.parametrize("surface", ["grating320", "grating480"])
def test_synthetic_slide_gives_a_line_at_speed_over_period(surface):
    sensor = MemsSensor(get_surface(surface), imperfections=QUIET)
    speed = 16.0
    windows = [sensor.window(_pressing_trace(375 * 4, speed))]
    x = windows[0][:, -250:]
    spectrum = np.abs(np.fft.rfft((x - x.mean(1, keepdims=True)) * np.hanning(250), axis=1))
    freqs = np.fft.rfftfreq(250, 1 / 380.0)
    peak = freqs[3 + np.argmax(spectrum[8, 3:])]
    expected = speed / get_surface(surface).period_um * 1e3
    assert abs(peak / expected - 1) < 0.1


def test_channels_see_normal_force_alike_and_shear_with_opposite_signs():
    sensor = MemsSensor(get_surface("paper"), imperfections=QUIET)
    out = sensor.window(_pressing_trace(375, 0.0)) - sensor.offset_mv[:, None]
    level = out[:, -20:].mean(1)  # [16] steady press: normal + shear along x
    for s in range(4):
        plus_along, minus_along, plus_across, minus_across = level[4 * s:4 * s + 4]
        assert plus_across == pytest.approx(minus_across, abs=1e-3)  # no shear across
        normal = plus_across  # all four arms see the normal load alike
        assert normal > 0
        shear = plus_along - normal
        # The surface drags the pad towards -x: the +along arm reads less, the -along more.
        assert shear < -0.1 * normal
        assert minus_along - normal == pytest.approx(-shear, abs=1e-3)


def test_imperfections_make_some_channels_worse_and_quantise():
    sensor = MemsSensor(get_surface("paper"))
    idle = sensor.window(_pressing_trace(375 * 4, 0.0, normal_n=0.0))  # no contact
    weak, noisy, humming, erratic = MemsImperfections().bad_channels
    good = [c for c in range(N_CHANNELS) if c not in (weak, noisy, humming, erratic)]
    white = np.diff(idle, axis=1).std(axis=1)  # sample-to-sample noise
    assert white[noisy] > 5 * np.median(white[good])
    spectrum = np.abs(np.fft.rfft(idle - idle.mean(1, keepdims=True), axis=1))
    at_50hz = spectrum[:, round(50 * idle.shape[1] / 380)]
    assert at_50hz[humming] > 10 * np.median(at_50hz[good])
    assert sensor.gain[weak] < 0.5 * np.median(sensor.gain[good])
    lsb = 2 * 2500.0 / 2**24
    assert np.allclose(np.round(idle / lsb) * lsb, idle, atol=1e-9)


def test_scripted_slide_over_each_grating_peaks_at_speed_over_period():
    for name in ("grating320", "grating480"):
        recording = ScriptedRecorder(FingerConfig(surface=name), seed=1).record(
            3, movements=("slide",))
        transform = SpectrumTransform(SpectrumConfig(channels=(8, 10, 11), notch_hz=None))
        spectra = torch.stack([transform.spectrum(torch.from_numpy(w))
                               for w in recording.mems])[torch.from_numpy(recording.label >= 0)]
        mean = spectra.mean((0, 1)).numpy()  # [63]
        freqs = SpectrumConfig().frequencies_hz().numpy()
        band = freqs > 9.0
        peak = freqs[band][np.argmax(mean[band])]
        speed = float(np.median(recording.summary["sensor_speed_mm_s"]))
        expected = speed / SURFACES[name].period_um * 1e3
        assert abs(peak / expected - 1) < 0.15, (name, peak, expected, speed)


def test_sensor_stream_state_round_trip():
    a = MemsSensor(get_surface("coarse_textile"), seed=4)
    a.window(_pressing_trace(375, 15.0))
    state = a.get_state()
    first = a.window(_pressing_trace(375, 15.0))
    b = MemsSensor(get_surface("coarse_textile"), seed=9)
    b.set_state(state)
    assert np.array_equal(first, b.window(_pressing_trace(375, 15.0)))


def test_movements_constant_is_the_recorders():
    assert MOVEMENTS == ("free", "tap", "slide")
