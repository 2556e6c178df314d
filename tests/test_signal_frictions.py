"""Issue 17's frictions of the signal path, each reproduced: the transform's options and
inputs, filters above Nyquist, new recordings, the abstractors' buffer, labels before the
first fit, standardisation, band averaging and the thread setting."""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest
import scipy.signal
import torch
from tensordict import TensorDict

import tactile_rl.threads
from tactile_rl.abstractors import AutoencoderAbstractor, KMeansAbstractor, make_abstractor
from tactile_rl.abstractors.scores import adjusted_rand_index, confusion, purity
from tactile_rl.threads import one_thread_for_small_work
from tactile_rl.transforms import SpectrumConfig, SpectrumTransform

RATE, T = 2200.0, 726  # a one-channel vibration sensor, 0.33 s windows


def vibration(n, f_hz=180.0, rate=RATE, seed=0):
    generator = np.random.default_rng(seed)
    t_s = np.arange(n) / rate
    return 5.0 + np.sin(2 * np.pi * f_hz * t_s) + 0.1 * generator.normal(size=n)


def test_keyword_options_and_a_whole_float_window_length():
    transform = SpectrumTransform(sample_rate_hz=RATE, window_length=0.33 * RATE,
                                  num_channels=1)
    assert transform.config.window_length == T and isinstance(transform.config.window_length,
                                                              int)
    assert transform.num_bins == T // 2 + 1
    again = SpectrumTransform(SpectrumConfig(channels=(0, 3)), log=False)
    assert again.config.channels == (0, 3) and not again.config.log
    with pytest.raises(TypeError, match=r"unknown option.*sample_rate"):
        SpectrumTransform(sample_rate=RATE)
    with pytest.raises(ValueError, match="whole number of samples"):
        SpectrumConfig(sample_rate_hz=RATE, window_length=0.3333 * RATE)


def test_a_one_channel_sensor_needs_no_channel_axis():
    transform = SpectrumTransform(sample_rate_hz=RATE, window_length=T, num_channels=1)
    reference = SpectrumTransform(sample_rate_hz=RATE, window_length=T, num_channels=1)
    signal = torch.from_numpy(vibration(3 * T)).reshape(3, T)
    for window in signal:  # [T] each
        spectrum = transform.spectrum(window)
        assert spectrum.shape == (T // 2 + 1,)
        assert torch.equal(spectrum, reference.spectrum(window[None])[0])
    batch = SpectrumTransform(sample_rate_hz=RATE, window_length=T, num_channels=1)
    assert batch.spectrum(signal).shape == (3, T // 2 + 1)  # [B, T]: three streams
    with pytest.raises(ValueError, match=r"\[\*batch, T\] for one channel.*2200 Hz"):
        batch.spectrum(torch.zeros(3, 100))


def test_a_plain_tensor_call_says_what_to_call():
    transform = SpectrumTransform()
    with pytest.raises(TypeError, match=r"transform.spectrum\(window\)"):
        transform(torch.zeros(16, 125))
    out = transform(TensorDict(mems=torch.zeros(2, 16, 125), batch_size=[2]))
    assert out["spectrum"].shape == (2, 16, 63)


def test_band_limits_include_both_ends():
    config = SpectrumConfig(sample_rate_hz=RATE, window_length=T, num_channels=1,
                            band_hz=(3.0, 500.0))
    freqs = config.frequencies_hz()
    # bins are k x 2200 / 726 = 3.03 k Hz: k = 1 (3.03 Hz) .. 165 (499.6 Hz)
    assert freqs.numel() == 165
    assert freqs[0] == pytest.approx(RATE / T) and freqs[-1] == pytest.approx(165 * RATE / T)
    on_edge = SpectrumConfig(sample_rate_hz=RATE, window_length=T, num_channels=1,
                             band_hz=(RATE / T, 2 * RATE / T))
    assert on_edge.frequencies_hz().numel() == 2  # both edge bins kept


def test_bands_average_neighbouring_bin_amplitudes():
    signal = torch.from_numpy(vibration(4 * T))
    options = {"sample_rate_hz": RATE, "window_length": T, "num_channels": 1,
               "band_hz": (3.0, 500.0), "log": False}
    bins = SpectrumTransform(**options).recording_spectra(signal)  # [4, 165]
    bands = SpectrumTransform(**options, bins_per_band=4).recording_spectra(signal)
    assert bands.shape == (4, 42)  # 41 bands of 4 and one of the last bin
    expected = torch.cat([bins[:, :164].reshape(4, 41, 4).mean(-1), bins[:, 164:]], dim=1)
    torch.testing.assert_close(bands, expected, rtol=1e-6, atol=1e-7)
    freqs = SpectrumConfig(**options, bins_per_band=4).frequencies_hz()
    assert freqs[0] == pytest.approx(2.5 * RATE / T)  # the mean of bins 1..4
    db = SpectrumTransform(**{**options, "log": True}, bins_per_band=4).recording_spectra(signal)
    torch.testing.assert_close(db, 20 * torch.log10(bands), rtol=0, atol=1e-4)


def test_log_is_the_default_and_is_the_db_of_the_amplitude():
    assert SpectrumConfig().log is True
    window = torch.randn(16, 125, generator=torch.Generator().manual_seed(0))
    db = SpectrumTransform().spectrum(window)
    amplitude = SpectrumTransform(log=False).spectrum(window)
    torch.testing.assert_close(db, 20 * torch.log10(amplitude.clamp_min(1e-8)), rtol=0,
                               atol=1e-4)


def test_another_sensor_must_name_its_rate_and_filters_must_fit_below_nyquist():
    with pytest.raises(ValueError, match=r"sample_rate_hz is required.*380 Hz is the paper "
                                          r"finger's"):
        SpectrumConfig(window_length=12, num_channels=16)
    with pytest.raises(ValueError, match="sample_rate_hz is required"):
        SpectrumTransform(num_channels=1)
    # 16 taxels at 35.6 Hz: the 50 Hz mains notch cannot exist there and is refused...
    with pytest.raises(ValueError, match=r"at or above the Nyquist frequency 17.8 Hz"):
        SpectrumConfig(sample_rate_hz=35.6, window_length=12, num_channels=16)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # ... and with notch_hz=None nothing warns
        config = SpectrumConfig(sample_rate_hz=35.6, window_length=12, num_channels=16,
                                notch_hz=None)
        SpectrumTransform(config)
    assert config.frequencies_hz()[-1] == pytest.approx(6 * 35.6 / 12)


def test_a_recording_is_its_own_new_stream_whatever_ran_before():
    """``recording_spectra`` equals scipy's filter over the whole recording (steady start),
    then numpy's Hann / rfft per window; it ignores and keeps the running streams."""
    config = SpectrumConfig(sample_rate_hz=RATE, window_length=T, num_channels=1, log=False,
                            notch_hz=None)
    transform = SpectrumTransform(config)
    transform.spectrum(torch.from_numpy(vibration(T, f_hz=60.0, seed=1)))  # a stream runs
    running = transform.filter_state.clone()
    signal = vibration(5 * T + 100, seed=2)
    got = transform.recording_spectra(torch.from_numpy(signal))
    assert torch.equal(transform.filter_state, running)
    sos = scipy.signal.butter(2, 0.5, btype="highpass", fs=RATE, output="sos")
    zi = scipy.signal.sosfilt_zi(sos) * signal[0]
    filtered, _ = scipy.signal.sosfilt(sos, signal, zi=zi)
    window = np.hanning(T + 1)[:-1]
    windows = filtered[:5 * T].reshape(5, T)
    expected = np.abs(np.fft.rfft(windows * window, axis=-1)) * 2.0 / window.sum()
    expected[:, 0] /= 2.0
    expected[:, -1] /= 2.0  # T even: the Nyquist bin is one-sided too
    np.testing.assert_allclose(got.numpy(), expected, rtol=0, atol=2e-6)
    # the same as streaming window by window from a fresh state
    fresh = SpectrumTransform(config)
    one_by_one = torch.stack([fresh.spectrum(torch.from_numpy(w)) for w in signal[:5 * T]
                              .reshape(5, T)])
    torch.testing.assert_close(got, one_by_one, rtol=0, atol=1e-5)


def test_a_changed_batch_names_the_way_out():
    transform = SpectrumTransform()
    transform.spectrum(torch.zeros(3, 16, 125))
    with pytest.raises(ValueError, match=r"reset_state.*recording_spectra"):
        transform.spectrum(torch.zeros(2, 16, 125))


def test_a_larger_update_than_the_buffer_warns_and_predict_refuses_before_the_first_fit():
    abstractor = KMeansAbstractor(3, 2, buffer_size=5)
    assert (abstractor(torch.zeros(4, 2)) == 0).all()  # the agent's first episode
    with pytest.raises(RuntimeError, match=r"not been fitted.*at least 3 observations"):
        abstractor.predict(torch.zeros(4, 2))
    abstractor.update(torch.zeros(2, 2))  # fewer than k: still not fitted
    assert not abstractor.fitted
    with pytest.warns(UserWarning, match="8 observations given but the buffer keeps only the "
                                         "last 5") as record:
        abstractor.update(torch.arange(16.0).reshape(8, 2))
    assert record[0].filename == __file__  # pointed at the caller's line
    assert abstractor.fitted and abstractor.predict(torch.zeros(1, 2)).shape == (1,)


def test_make_abstractor_names_the_missing_feature_count():
    with pytest.raises(ValueError, match=r"needs num_features=D"):
        make_abstractor("kmeans", 3)
    with pytest.raises(ValueError, match=r"needs num_features=D"):
        make_abstractor("autoencoder", 3)


def loud_nuisance_data(seed=0, n=300):
    """``(x [n, 6], truth [n])``: the 3 clusters lie in features 0-2 (2 units apart, noise
    0.3); features 3-5 are loud noise (std 20) that carries no cluster."""
    generator = torch.Generator().manual_seed(seed)
    truth = torch.randint(3, (n,), generator=generator)
    centres = 2.0 * torch.eye(3, dtype=torch.float64)
    signal = centres[truth] + 0.3 * torch.randn(n, 3, generator=generator, dtype=torch.float64)
    nuisance = 20.0 * torch.randn(n, 3, generator=generator, dtype=torch.float64)
    return torch.cat([signal, nuisance], dim=1), truth


def test_standardisation_lets_quiet_features_count():
    """Raw k-means splits the loud nuisance features; on z-scores (the nuisance features then
    have unit variance like the others, the cluster features a larger one) it finds the
    planted clusters."""
    x, truth = loud_nuisance_data()
    raw = KMeansAbstractor(3, 6, buffer_size=300, seed=0)
    raw.update(x)
    z = KMeansAbstractor(3, 6, buffer_size=300, seed=0, standardize=True)
    z.update(x)
    assert adjusted_rand_index(raw.predict(x), truth) < 0.2
    assert adjusted_rand_index(z.predict(x), truth) > 0.95
    torch.testing.assert_close(z.feature_mean, x.mean(0))
    torch.testing.assert_close(z.feature_std, x.std(0, correction=0))
    assert z.centres()[:, :3].max() > 1.5  # the means stay in observation units


def test_standardised_kmeans_round_trips_and_refuses_a_mismatched_checkpoint():
    x, _ = loud_nuisance_data()
    original = KMeansAbstractor(3, 6, buffer_size=100, seed=0, standardize=True)
    original.update(x[:100])
    buffer = io.BytesIO()
    torch.save(original.state_dict(), buffer)
    buffer.seek(0)
    state = torch.load(buffer, weights_only=True)
    resumed = KMeansAbstractor(3, 6, buffer_size=100, seed=9, standardize=True)
    resumed.load_state_dict(state)
    for start in (100, 150, 200):  # the warm-started updates agree bit for bit
        original.update(x[start:start + 50])
        resumed.update(x[start:start + 50])
        assert torch.equal(original.means, resumed.means)
        assert torch.equal(original.feature_std, resumed.feature_std)
    with pytest.raises((ValueError, RuntimeError), match=r"feature_mean|standardize"):
        KMeansAbstractor(3, 6, buffer_size=100).load_state_dict(state)


def test_autoencoder_standardisation_can_be_switched_off():
    x, _ = loud_nuisance_data(n=120)
    off = AutoencoderAbstractor(3, 6, buffer_size=120, standardize=False)
    off.update(x)
    assert torch.equal(off.feature_mean, torch.zeros(6))
    assert torch.equal(off.feature_std, torch.ones(6))
    on = AutoencoderAbstractor(3, 6, buffer_size=120)
    on.update(x)
    torch.testing.assert_close(on.feature_std.double(), x.std(0, correction=0), rtol=1e-5,
                               atol=0)


class FakeThreads:
    """torch's thread setting, faked: a real set_num_threads(2) would plant torch 2.13.0's
    oneMKL fault (tactile_rl.threads) in the test process."""

    def __init__(self, threads: int) -> None:
        self.threads, self.calls = threads, []

    def get(self) -> int:
        return self.threads

    def set(self, threads: int) -> None:
        self.calls.append(threads)
        self.threads = threads


def test_small_work_switches_torch_to_one_thread_once_and_never_back(monkeypatch):
    fake = FakeThreads(2)
    monkeypatch.setattr(torch, "get_num_threads", fake.get)
    monkeypatch.setattr(torch, "set_num_threads", fake.set)
    one_thread_for_small_work(1 << 30)  # large work keeps the caller's threads
    assert fake.calls == []
    SpectrumTransform().spectrum(torch.zeros(16, 125))
    KMeansAbstractor(2, 3).update(torch.randn(10, 3))
    assert fake.calls == [1]  # once, and never set back to 2
    fake.threads = 2
    monkeypatch.setattr(tactile_rl.threads, "AUTO_ONE_THREAD", False)
    one_thread_for_small_work(10)
    assert fake.calls == [1] and fake.threads == 2  # switched off: untouched


def test_scores_against_hand_counts():
    clusters = [0, 0, 1, 1, 1, 2]
    labels = ["a", "a", "a", "b", "b", "b"]
    table, label_values, cluster_values = confusion(clusters, labels)
    assert label_values == ["a", "b"] and cluster_values == [0, 1, 2]
    assert table.tolist() == [[2, 1, 0], [0, 2, 1]]
    assert purity(clusters, labels) == pytest.approx(5 / 6)  # 2 + 2 + 1 of 6
    # the textbook example: {0,0,1,1} against {0,0,1,2} gives 4/7
    assert adjusted_rand_index([0, 0, 1, 2], [0, 0, 1, 1]) == pytest.approx(4 / 7)
    assert adjusted_rand_index([5, 5, 7, 7], ["x", "x", "y", "y"]) == 1.0
