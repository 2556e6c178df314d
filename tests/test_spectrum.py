"""SpectrumTransform against physical truth and scipy: bins, notch, drift, streaming, resets."""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pytest
import scipy.signal
import torch
from sinusoid_env import SinusoidWindowEnv
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from tactile_rl.transforms import (
    SpectrumConfig,
    SpectrumTransform,
    channel_quality_db,
    select_channels,
)

FS_HZ = 380.0
T = 125


def reference_sos(fs_hz: float = FS_HZ) -> np.ndarray:
    """The paper's filters, designed here independently of the package."""
    highpass = scipy.signal.butter(2, 0.5, btype="highpass", fs=fs_hz, output="sos")
    notch = scipy.signal.tf2sos(*scipy.signal.iirnotch(50.0, 30.0, fs=fs_hz))
    return np.vstack([highpass, notch])


def tone_stream(frequencies_hz, amplitudes, n_samples, fs_hz=FS_HZ, offset=0.0):
    """``[n_samples]`` float64: a sum of sines plus an offset."""
    t_s = np.arange(n_samples) / fs_hz
    signal = np.full(n_samples, offset, dtype=np.float64)
    for f_hz, amplitude in zip(frequencies_hz, amplitudes, strict=True):
        signal += amplitude * np.sin(2 * np.pi * f_hz * t_s)
    return signal


def run_stream(transform: SpectrumTransform, stream: np.ndarray, channels: int = 16):
    """Feed ``stream`` ``[N]`` (the same on every channel) window by window; last spectrum."""
    windows = torch.from_numpy(stream).reshape(-1, T)
    spectrum = None
    for window in windows:
        spectrum = transform.spectrum(window.expand(channels, T))
    assert spectrum is not None
    return spectrum


def amplitude(**overrides) -> SpectrumTransform:
    """The transform with amplitude (not dB) output: the physical checks read amplitudes."""
    return SpectrumTransform(SpectrumConfig(log=False, **overrides))


def unfiltered(**overrides) -> SpectrumTransform:
    return amplitude(highpass_hz=None, notch_hz=None, **overrides)


def test_paper_defaults_give_63_bins_up_to_190_hz():
    transform = SpectrumTransform(SpectrumConfig(channels=(1, 6, 12)))
    freqs = transform.config.frequencies_hz()
    assert transform.num_bins == 63 and freqs[0] == 0.0 and 188.0 < freqs[-1] < 190.0
    assert transform.spectrum(torch.randn(5, 16, T)).shape == (5, 3, 63)
    assert transform.num_features == 189


@pytest.mark.parametrize("f_hz", [5.0, 12.0, 25.0, 30.0, 55.0, 77.7, 100.0, 133.3, 150.0])
def test_sinusoid_peaks_in_its_bin(f_hz):
    spectrum = run_stream(amplitude(), tone_stream([f_hz], [2.0], 4 * T, offset=7.0))
    expected_bin = f_hz * T / FS_HZ  # bins are fs / T = 3.04 Hz apart
    peak = spectrum[0].argmax().item()
    assert abs(peak - expected_bin) <= 1.0
    # Amplitude scaling: between 0.85 A (a tone between two bins) and A (on a bin centre).
    assert 0.85 * 2.0 <= spectrum[0].max().item() <= 2.0 * 1.001


def test_50_hz_tone_is_attenuated_by_30_db_and_30_hz_kept():
    stream = tone_stream([50.0, 30.0], [1.0, 1.0], 8 * T)
    filtered = run_stream(amplitude(), stream)[0]
    raw = run_stream(unfiltered(), stream)[0]
    bins_50 = [16, 17]  # 50 Hz is bin 16.45
    attenuation_db = 20 * torch.log10(raw[bins_50].max() / filtered[bins_50].max())
    assert attenuation_db >= 30.0
    bin_30 = round(30.0 * T / FS_HZ)
    assert abs(20 * math.log10(filtered[bin_30] / raw[bin_30])) < 0.5


def test_dc_offset_and_slow_drift_are_removed():
    n = 30 * T  # ~10 s
    t_s = np.arange(n) / FS_HZ
    drift = 500.0 + 40.0 * t_s + 20.0 * np.sin(2 * np.pi * 0.05 * t_s)
    stream = drift + np.sin(2 * np.pi * 20.0 * t_s)
    filtered = run_stream(amplitude(), stream)[0]
    raw = run_stream(unfiltered(), stream)[0]
    low = [0, 1]  # 0 and 3 Hz
    # A 2nd-order high-pass at 0.5 Hz removes the offset and the ramp entirely and damps
    # 0.05 Hz by (0.05 / 0.5)^2 = -40 dB.
    assert (20 * torch.log10(raw[low] / filtered[low]) >= 30.0).all()
    assert filtered[low].max() < 0.05
    line = round(20.0 * T / FS_HZ)
    assert abs(20 * math.log10(filtered[line] / raw[line])) < 0.5


@pytest.mark.parametrize("initial_state", ["steady", "zero"])
@pytest.mark.parametrize(("fs_hz", "window_length"), [(380.0, 125), (1000.0, 300)])
def test_window_by_window_equals_the_whole_stream(initial_state, fs_hz, window_length):
    generator = np.random.default_rng(0)
    n_windows, channels = 12, (1, 4, 9)
    n = n_windows * window_length
    offsets = generator.uniform(-200, 200, size=(3, 16, 1))
    stream = offsets + np.cumsum(generator.normal(size=(3, 16, n)), axis=-1)  # offset + walk
    config = SpectrumConfig(sample_rate_hz=fs_hz, window_length=window_length,
                            channels=channels, initial_state=initial_state)
    transform = SpectrumTransform(config)
    pieces = [transform.filter(torch.from_numpy(stream[..., k * window_length:
                                                         (k + 1) * window_length]))
              for k in range(n_windows)]
    streamed = torch.cat(pieces, dim=-1).numpy()

    sos = reference_sos(fs_hz)
    selected = stream[:, list(channels)]  # [3, 3, n]
    zi = np.zeros((sos.shape[0], 3, 3, 2))
    if initial_state == "steady":
        zi = scipy.signal.sosfilt_zi(sos)[:, None, None, :] * selected[None, ..., 0, None]
    whole, _ = scipy.signal.sosfilt(sos, selected, axis=-1, zi=zi)
    np.testing.assert_allclose(streamed, whole, rtol=0, atol=1e-6)


def reference_spectra(signal: np.ndarray) -> np.ndarray:
    """``[..., 63]`` amplitude spectra of already-filtered ``[..., T]`` windows."""
    window = np.hanning(T + 1)[:-1]  # periodic Hann
    amplitude = np.abs(np.fft.rfft(signal * window, axis=-1)) * 2.0 / window.sum()
    amplitude[..., 0] /= 2.0
    return amplitude


def make_env(batch=3, channels=2, offset=5.0):
    frequency = torch.linspace(10.0, 60.0, batch * channels).reshape(batch, channels)
    return SinusoidWindowEnv(frequency, torch.ones(batch, channels),
                             torch.full((batch, channels), offset))


def test_partial_reset_clears_only_the_masked_elements():
    base = make_env()
    config = SpectrumConfig(sample_rate_hz=FS_HZ, num_channels=2, log=False)
    env = TransformedEnv(base, SpectrumTransform(config))
    transform = env.transform
    td = env.reset()
    for _ in range(3):
        td = env.step(td.set("action", torch.zeros(3, dtype=torch.long)))["next"]
    before = transform.filter_state.clone()
    mask = torch.tensor([[False], [True], [False]])
    td = env.reset(TensorDict(_reset=mask, batch_size=[3]))
    after = transform.filter_state
    assert torch.equal(after[0], before[0]) and torch.equal(after[2], before[2])
    assert not torch.equal(after[1], before[1])
    spectra = []
    for _ in range(2):
        td = env.step(td.set("action", torch.zeros(3, dtype=torch.long)))["next"]
        spectra.append(td["spectrum"])

    # Independent truth: each element's own history, filtered in one piece by scipy.
    sos = reference_sos()
    histories = {0: 6, 1: 3, 2: 6}  # windows since the element's stream started
    for element, n_windows in histories.items():
        signal = base.signal(torch.zeros(3, dtype=torch.long), n_windows * T)[element]
        signal = signal.to(torch.float32).to(torch.float64).numpy()  # the env emits float32
        zi = scipy.signal.sosfilt_zi(sos)[:, None, :] * signal[None, :, 0, None]
        filtered, _ = scipy.signal.sosfilt(sos, signal, axis=-1, zi=zi)
        windows = filtered.reshape(2, n_windows, T)[:, -2:]  # [C, 2, T] the last two
        expected = reference_spectra(windows).transpose(1, 0, 2)  # [2, C, F]
        got = torch.stack([s[element] for s in spectra]).numpy()
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-4)


@pytest.mark.parametrize("batch", [(), (4,)])
@pytest.mark.parametrize("flatten", [False, True])
def test_check_env_specs_in_a_transformed_env(batch, flatten):
    channels = 3
    frequency = torch.full((*batch, channels), 25.0)
    base = SinusoidWindowEnv(frequency, torch.ones(*batch, channels),
                             torch.zeros(*batch, channels))
    config = SpectrumConfig(sample_rate_hz=FS_HZ, num_channels=channels, channels=(0, 2),
                            flatten=flatten)
    env = TransformedEnv(base, SpectrumTransform(config))
    check_env_specs(env, seed=0)
    shape = (*batch, 2 * 63) if flatten else (*batch, 2, 63)
    assert env.observation_spec["spectrum"].shape == shape
    assert env.reset()["spectrum"].shape == shape


def test_env_with_the_wrong_window_shape_is_rejected():
    with pytest.raises(ValueError, match="set num_channels and window_length"):
        TransformedEnv(make_env(channels=2), SpectrumTransform()).observation_spec  # noqa: B018


def test_notch_at_or_above_nyquist_is_refused_and_none_works():
    fs_hz, window_length = 90.0, 45  # Nyquist 45 Hz < 50 Hz
    with pytest.raises(ValueError, match=r"notch_hz = 50 Hz is at or above the Nyquist "
                                          r"frequency 45 Hz.*set notch_hz=None"):
        SpectrumTransform(sample_rate_hz=fs_hz, window_length=window_length)
    transform = SpectrumTransform(sample_rate_hz=fs_hz, window_length=window_length,
                                  notch_hz=None, log=False)
    n = 6 * window_length
    t_s = np.arange(n) / fs_hz
    stream = 100.0 + np.sin(2 * np.pi * 12.0 * t_s)
    for k in range(6):
        window = torch.from_numpy(stream[k * window_length:(k + 1) * window_length])
        spectrum = transform.spectrum(window.expand(16, window_length))[0]
    assert abs(spectrum.argmax().item() - 12.0 * window_length / fs_hz) <= 1.0
    assert spectrum[0] < 0.05  # the high-pass still removed the offset
    with pytest.raises(ValueError, match="Nyquist"):
        SpectrumTransform(sample_rate_hz=100.0, window_length=50)


@pytest.mark.parametrize(("overrides", "message"), [
    ({"sample_rate_hz": -380.0}, "sample_rate_hz must be a positive number"),
    ({"sample_rate_hz": 0.0}, "sample_rate_hz must be a positive number"),
    ({"window_length": 4, "sample_rate_hz": 380.0}, "window_length must be an integer >= 8"),
    ({"window_length": 4}, "sample_rate_hz is required"),
    ({"window_length": 726.5, "sample_rate_hz": 2200.0}, "whole number of samples"),
    ({"bins_per_band": 0}, "bins_per_band must be"),
    ({"channels": (0, 16)}, r"channel index \[16\] out of range"),
    ({"channels": (-1,)}, r"channel index \[-1\] out of range"),
    ({"channels": (2, 2)}, "must not repeat"),
    ({"highpass_hz": 200.0}, "highpass_hz must be in"),
    ({"highpass_hz": -0.5}, "highpass_hz must be in"),
    ({"notch_q": 0.0}, "notch_q must be > 0"),
    ({"band_hz": (20.0, 21.0)}, "contains no bin"),
    ({"band_hz": (30.0, 10.0)}, "band_hz must be"),
])
def test_bad_arguments_give_clear_errors(overrides, message):
    with pytest.raises(ValueError, match=message):
        SpectrumTransform(SpectrumConfig(**overrides))


def test_wrong_window_shape_is_a_clear_error():
    transform = SpectrumTransform()
    with pytest.raises(ValueError, match=r"must have shape \[\*batch, 16, 125\]"):
        transform.spectrum(torch.zeros(4, 16, 100))


def test_band_log_and_flatten_options():
    stream = tone_stream([40.0], [1.0], 4 * T)
    linear = run_stream(amplitude(band_hz=(10.0, 100.0)), stream)
    log = run_stream(SpectrumTransform(SpectrumConfig(band_hz=(10.0, 100.0), log=True)), stream)
    freqs = SpectrumConfig(band_hz=(10.0, 100.0)).frequencies_hz()
    assert freqs.min() >= 10.0 and freqs.max() <= 100.0 and linear.shape[-1] == len(freqs)
    torch.testing.assert_close(log, 20 * torch.log10(linear.clamp_min(1e-8)), rtol=0, atol=1e-4)
    flat = run_stream(SpectrumTransform(SpectrumConfig(channels=(0, 3), flatten=True)), stream)
    assert flat.shape == (2 * 63,)


def test_state_dict_round_trip_continues_the_stream_exactly():
    generator = torch.Generator().manual_seed(0)
    windows = torch.randn(6, 2, 16, T, generator=generator) + 50.0
    first = SpectrumTransform(SpectrumConfig(channels=(0, 7, 15)))
    for window in windows[:4]:
        first.spectrum(window)
    buffer = io.BytesIO()
    torch.save(first.state_dict(), buffer)
    buffer.seek(0)
    second = SpectrumTransform(SpectrumConfig(channels=(0, 7, 15)))
    second.load_state_dict(torch.load(buffer, weights_only=True))
    for window in windows[4:]:
        assert torch.equal(first.spectrum(window), second.spectrum(window))


def test_forward_on_a_tensordict_advances_the_stream():
    transform = SpectrumTransform(SpectrumConfig(channels=(0,)))
    windows = torch.randn(2, 3, 16, T, generator=torch.Generator().manual_seed(1))
    reference = SpectrumTransform(SpectrumConfig(channels=(0,)))
    for window in windows:
        out = transform(TensorDict(mems=window, batch_size=[3]))
        assert torch.equal(out["spectrum"], reference.spectrum(window))
    with pytest.raises(ValueError, match="reset the env"):
        transform.spectrum(torch.zeros(5, 16, T))
    transform.reset_state()
    assert transform.spectrum(torch.zeros(5, 16, T)).shape == (5, 1, 63)


def calibration_recordings(n_samples=20 * T):
    """16 channels: 3, 8, 13 carry contact well, 5 is dead, 0 has strong mains hum."""
    generator = np.random.default_rng(3)
    t_s = np.arange(n_samples) / FS_HZ
    offsets = generator.uniform(-1e3, 1e3, size=(16, 1))

    def record(contact: bool) -> torch.Tensor:
        noise = generator.normal(scale=0.2, size=(16, n_samples))
        hum = np.zeros((16, n_samples))
        hum[0] = 30.0 * np.sin(2 * np.pi * 50.0 * t_s)
        texture = np.zeros((16, n_samples))
        if contact:
            gain = np.full((16, 1), 0.1)
            gain[[3, 8, 13]] = 2.0
            texture = gain * (np.sin(2 * np.pi * 25.0 * t_s) + np.sin(2 * np.pi * 4.0 * t_s))
        signal = offsets + noise + hum + texture
        signal[5] = 0.0
        return torch.from_numpy(signal)

    return record(True), record(False)


def test_channel_selection_picks_the_channels_that_carry_contact():
    contact, free = calibration_recordings()
    quality = channel_quality_db(contact, free)
    assert quality[5] == -math.inf
    assert quality[[3, 8, 13]].min() > 20.0 > quality[[1, 2, 4, 6, 7]].max()
    assert select_channels(contact, free) == (3, 8, 13)
    assert len(select_channels(contact, free, num_selected=5)) == 5
    config = dataclasses.replace(SpectrumConfig(), channels=select_channels(contact, free))
    assert SpectrumTransform(config).num_features == 3 * 63
    with pytest.raises(ValueError, match="num_selected"):
        select_channels(contact, free, num_selected=17)
    with pytest.raises(ValueError, match="at least one window"):
        select_channels(contact[:, :10], free)


def test_reset_state_masks():
    transform = SpectrumTransform(SpectrumConfig(channels=(0,)))
    transform.reset_state(torch.tensor([True, False]))  # nothing running yet: a no-op
    windows = torch.randn(3, 16, T, generator=torch.Generator().manual_seed(2)) + 10.0
    transform.spectrum(windows)
    running = transform.filter_state.clone()
    transform.reset_state(torch.tensor([[False], [True], [False]]))
    assert transform.fresh.tolist() == [False, True, False]
    assert torch.equal(transform.filter_state[[0, 2]], running[[0, 2]])
    assert (transform.filter_state[1] == 0).all()
    with pytest.raises(ValueError, match="does not match"):
        transform.reset_state(torch.ones(5, dtype=torch.bool))


def stream_truth(signal: np.ndarray, start: int = 0) -> np.ndarray:
    """``signal`` ``[C, N]`` from sample ``start`` on, filtered in one piece by scipy from a
    steady state at that sample (a stream that starts there)."""
    sos = reference_sos()
    part = signal[:, start:]
    zi = scipy.signal.sosfilt_zi(sos)[:, None, :] * part[None, :, 0, None]
    return scipy.signal.sosfilt(sos, part, axis=-1, zi=zi)[0]


@pytest.mark.parametrize("across", [True, False])
def test_stream_across_resets_or_restarted_at_each_reset(across):
    base = SinusoidWindowEnv(torch.tensor([[24.32, 45.6]]), torch.tensor([[1.0, 0.5]]),
                             torch.tensor([[5.0, -3.0]]), continuous=True, lead_samples=T)
    config = SpectrumConfig(sample_rate_hz=FS_HZ, num_channels=2, log=False,
                            stream_across_resets=across)
    env = TransformedEnv(base, SpectrumTransform(config, lead_key="lead"))
    action = torch.zeros(1, dtype=torch.long)
    spectra = [env.reset()["spectrum"]]  # samples [T, 2T): the first reset's window
    for _ in range(3):
        spectra.append(env.step(TensorDict(action=action, batch_size=[1]))["next", "spectrum"])
    reset = env.reset()  # the lead [5T, 6T) (filtered, not observed), then [6T, 7T)
    assert "lead" not in reset
    spectra.append(reset["spectrum"])
    for _ in range(2):
        spectra.append(env.step(TensorDict(action=action, batch_size=[1]))["next", "spectrum"])
    got = torch.cat(spectra).numpy()  # [7 windows, C, F]: samples [T, 5T) and [6T, 9T)

    signal = base.signal(torch.zeros(1, dtype=torch.long), 9 * T)[0]
    signal = signal.to(torch.float32).to(torch.float64).numpy()  # the env emits float32
    # The whole session is one stream from the first reset's lead on ...
    whole = stream_truth(signal, 0)
    # ... or, without stream_across_resets, a second stream starts at the second reset (with
    # its lead).
    restarted = np.pad(stream_truth(signal, 5 * T), ((0, 0), (5 * T, 0)))
    before = [whole[:, w * T:(w + 1) * T] for w in range(1, 5)]
    after = [(whole if across else restarted)[:, w * T:(w + 1) * T] for w in range(6, 9)]
    expected = reference_spectra(np.stack(before + after))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-4)
    # The two readings differ at the reset (the high-pass transient of a restart) ...
    other = (restarted if across else whole)[:, 6 * T:7 * T]
    assert np.abs(reference_spectra(other[None]) - got[4]).max() > 10 * 1e-4
    # ... and the tones peak in their bins either way (24.32 Hz: bin 8, 45.6 Hz: bin 15).
    assert got[-1].argmax(-1).tolist() == [8, 15]
    np.testing.assert_allclose(got[-1].max(-1), [1.0, 0.5], rtol=0.02)


def test_a_lost_window_reads_nan_and_restarts_the_stream():
    base = SinusoidWindowEnv(torch.tensor([[24.32, 45.6]]), torch.tensor([[1.0, 0.5]]),
                             torch.tensor([[5.0, -3.0]]), lost=(2,))
    config = SpectrumConfig(sample_rate_hz=FS_HZ, num_channels=2, log=False)
    env = TransformedEnv(base, SpectrumTransform(config, valid_key="window_valid"))
    action = TensorDict(action=torch.zeros(1, dtype=torch.long), batch_size=[1])
    env.reset()  # samples [0, T)
    spectra = [env.step(action.clone())["next", "spectrum"][0] for _ in range(5)]
    assert torch.isnan(spectra[2]).all() and torch.isfinite(spectra[3]).all()
    signal = base.signal(torch.zeros(1, dtype=torch.long), 6 * T)[0]
    signal = signal.to(torch.float32).to(torch.float64).numpy()
    whole, restarted = stream_truth(signal, 0), stream_truth(signal, 4 * T)
    expected = reference_spectra(np.stack([whole[:, T:2 * T], whole[:, 2 * T:3 * T],
                                           restarted[:, :T], restarted[:, T:2 * T]]))
    got = torch.stack([spectra[0], spectra[1], spectra[3], spectra[4]]).numpy()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-4)
