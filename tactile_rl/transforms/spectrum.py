"""SpectrumTransform: MEMS windows to filtered magnitude spectra (paper section 3.2.1,
docs/design.md#signal-pipeline).

Per window ``[*batch, C, T]`` read from ``mems``:

1. keep the selected channels (by hand, or chosen by
   :func:`tactile_rl.transforms.channel_selection.select_channels` from a calibration
   recording; the paper keeps its three best channels);
2. high-pass (0.5 Hz) and notch (50 Hz) them as a stream: the IIR state of every batch
   element carries over from its previous window and is cleared when that element resets
   (or, with ``stream_across_resets``, carries across the reset too: a sensor that runs on
   between episodes);
3. Hann window, ``torch.fft.rfft`` magnitude scaled to amplitude (the Hann window's coherent
   gain is divided out, so a sinusoid of amplitude A at a bin's centre reads A, and between
   two bins at least 0.85 A), optionally in dB; keep the bins of the band.

At the paper's 380 Hz and T = 125 every one of the 63 bins (0 to 188.5 Hz in steps of
3.04 Hz) is kept, and ``spectrum`` is ``[*batch, channels, 63]`` (or flattened).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields, replace
from typing import Any, Literal

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.data import Composite, TensorSpec, Unbounded
from torchrl.envs.transforms import Transform

from tactile_rl.threads import one_thread_for_small_work
from tactile_rl.transforms.iir import BlockSosFilter, design_filter_sos

FINGER_SAMPLE_RATE_HZ = 380.0
"""The paper finger's MEMS sampling rate (section 3.2.1), the default of ``sample_rate_hz``."""
FINGER_WINDOW_LENGTH = 125
"""The paper finger's window: round(0.33 s x 380 Hz) samples."""
FINGER_NUM_CHANNELS = 16
"""The 2x2 MEMS array's channels."""
MIN_WINDOW_LENGTH = 8
"""Fewest samples per window: a Hann window of fewer has almost no usable bins."""

InitialState = Literal["steady", "zero"]


@dataclass(frozen=True)
class SpectrumConfig:
    """Parameters of :class:`SpectrumTransform`; defaults are the paper's finger (section 3.2.1)."""

    sample_rate_hz: float = math.nan
    """Sampling rate of the stream (Hz). Left unset, it is the paper finger's 380 Hz, and
    then ``window_length`` and ``num_channels`` must be the finger's too: a config for any
    other sensor must name its rate (a forgotten rate would label every bin wrongly)."""
    window_length: int = FINGER_WINDOW_LENGTH
    """Samples per window T (the paper: round(0.33 s x 380 Hz) = 125). A whole float
    (``0.33 * 2200 = 726.0``) is converted; a fractional one is an error."""
    num_channels: int = FINGER_NUM_CHANNELS
    """Channels C of the incoming windows (the 2x2 MEMS array: 16). With 1, windows may
    also come without a channel axis (``[*batch, T]``); the output then has none either."""
    channels: tuple[int, ...] | None = None
    """Channels kept, in this order; None keeps all. The paper keeps its 3 best: choose them
    with ``select_channels`` on a calibration recording, or give them by hand."""
    highpass_hz: float | None = 0.5
    """Butterworth high-pass cut-off (Hz); None for none."""
    highpass_order: int = 2
    """High-pass order (2 also removes a linear drift)."""
    notch_hz: float | None = 50.0
    """Mains notch centre (Hz); None for none. A notch at or above Nyquist cannot exist at
    the rate and is refused (at 35.6 Hz, say, set ``notch_hz=None``)."""
    notch_q: float = 30.0
    """Notch quality factor (centre / -3 dB bandwidth: 50 Hz / 30 = 1.7 Hz wide)."""
    band_hz: tuple[float, float] | None = None
    """Bins kept: those whose frequency lies in [low, high] Hz, both ends included (at
    2200 Hz and T = 726 bins are 3.03 Hz apart and ``(3, 500)`` keeps the 165 bins from
    3.03 to 499.6 Hz); None keeps all ``T // 2 + 1`` bins from 0 Hz to Nyquist. What the
    band does to clustering: README, "Clustering recordings"."""
    bins_per_band: int = 1
    """Average this many neighbouring kept bins (their amplitudes, before the log) into one
    band; the last band averages what is left. 1 keeps every bin. Fewer, smoother features:
    on the simulated finger it changed little (README, "Clustering recordings")."""
    log: bool = True
    """Return 20 log10(amplitude) (dB) instead of the amplitude. On by default: k-means on
    amplitude spectra is dominated by the few loud low-frequency bins (measured on the
    simulated finger and on real recordings: README, "Clustering recordings")."""
    log_floor: float = 1e-8
    """Amplitude floor under the log (so that a zero bin gives a finite dB value)."""
    flatten: bool = False
    """Write ``[*batch, channels * bins]`` instead of ``[*batch, channels, bins]``."""
    initial_state: InitialState = "steady"
    """Filter state at a stream's start: ``steady`` (as if the signal had been constant at the
    window's first sample forever, so a sensor offset leaves no start-up transient) or
    ``zero`` (scipy's default, which rings on an offset for a few windows)."""

    stream_across_resets: bool = False
    """Keep each element's filter state across an env reset: the reset's window (after the
    samples of ``lead_key``, if any) continues the stream, for a sensor that runs on between
    the agent's episodes, as the finger's does. False: a reset starts the element's stream
    afresh (``initial_state``)."""

    def __post_init__(self) -> None:
        if math.isnan(self.sample_rate_hz):
            if (self.window_length, self.num_channels) != (FINGER_WINDOW_LENGTH,
                                                           FINGER_NUM_CHANNELS):
                raise ValueError(
                    f"sample_rate_hz is required for windows of {self.window_length!r} "
                    f"samples x {self.num_channels!r} channels: the default "
                    f"{FINGER_SAMPLE_RATE_HZ:g} Hz is the paper finger's (125 x 16); give "
                    f"your sensor's rate")
            object.__setattr__(self, "sample_rate_hz", FINGER_SAMPLE_RATE_HZ)
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0.0):
            raise ValueError(
                f"sample_rate_hz must be a positive number, got {self.sample_rate_hz!r}")
        if (isinstance(self.window_length, bool)
                or not isinstance(self.window_length, numbers.Real)
                or int(self.window_length) != self.window_length):
            raise ValueError(
                f"window_length must be a whole number of samples, got "
                f"{self.window_length!r} (round it, e.g. round(0.33 * rate))")
        object.__setattr__(self, "window_length", int(self.window_length))
        if self.window_length < MIN_WINDOW_LENGTH:
            raise ValueError(
                f"window_length must be an integer >= {MIN_WINDOW_LENGTH} samples (a shorter "
                f"Hann window leaves almost no usable bins), got {self.window_length!r}")
        if int(self.bins_per_band) != self.bins_per_band or self.bins_per_band < 1:
            raise ValueError(f"bins_per_band must be an integer >= 1, got "
                             f"{self.bins_per_band!r}")
        object.__setattr__(self, "bins_per_band", int(self.bins_per_band))
        if int(self.num_channels) != self.num_channels or self.num_channels < 1:
            raise ValueError(f"num_channels must be an integer >= 1, got {self.num_channels!r}")
        object.__setattr__(self, "num_channels", int(self.num_channels))
        if self.channels is not None:
            channels = tuple(int(c) for c in self.channels)
            object.__setattr__(self, "channels", channels)
            if not channels:
                raise ValueError("channels must name at least one channel (or be None for all)")
            bad = [c for c in channels if not 0 <= c < self.num_channels]
            if bad:
                raise ValueError(
                    f"channel index {bad} out of range: windows have {self.num_channels} "
                    f"channels, 0..{self.num_channels - 1}")
            if len(set(channels)) != len(channels):
                raise ValueError(f"channels must not repeat, got {list(channels)}")
        if self.band_hz is not None:
            low, high = (float(f) for f in self.band_hz)
            object.__setattr__(self, "band_hz", (low, high))
            if not 0.0 <= low <= high:
                raise ValueError(f"band_hz must be (low, high) with 0 <= low <= high, "
                                 f"got {self.band_hz!r}")
            if not self.bin_mask().any():
                raise ValueError(
                    f"band_hz {self.band_hz} contains no bin of a {self.window_length}-sample "
                    f"window at {self.sample_rate_hz:g} Hz (bins are "
                    f"{self.sample_rate_hz / self.window_length:.3g} Hz apart, up to "
                    f"{self.sample_rate_hz / 2:g} Hz)")
        # The filters must exist at this rate (a notch at or above Nyquist is refused).
        design_filter_sos(self.sample_rate_hz, highpass_hz=self.highpass_hz,
                          highpass_order=self.highpass_order, notch_hz=self.notch_hz,
                          notch_q=self.notch_q)
        if not self.log_floor > 0.0:
            raise ValueError(f"log_floor must be > 0, got {self.log_floor!r}")
        if not isinstance(self.stream_across_resets, bool):
            raise ValueError(f"stream_across_resets must be True or False, got "
                             f"{self.stream_across_resets!r}")
        if self.initial_state not in ("steady", "zero"):
            raise ValueError(
                f"initial_state must be 'steady' or 'zero', got {self.initial_state!r}")

    @property
    def selected(self) -> tuple[int, ...]:
        """The channel indices kept (all of them when ``channels`` is None)."""
        return self.channels if self.channels is not None else tuple(range(self.num_channels))

    def bin_mask(self) -> Tensor:
        """``[T // 2 + 1]`` bool, the rfft bins inside the band."""
        freqs = torch.fft.rfftfreq(self.window_length, d=1.0 / self.sample_rate_hz,
                                   dtype=torch.float64)
        if self.band_hz is None:
            return torch.ones_like(freqs, dtype=torch.bool)
        low, high = self.band_hz
        tolerance = 1e-9 * self.sample_rate_hz
        return (freqs >= low - tolerance) & (freqs <= high + tolerance)

    def band_matrix(self) -> Tensor:
        """``[kept bins, bands]`` float64: column b averages the kept bins of band b."""
        n_bins = int(self.bin_mask().sum())
        band = torch.arange(n_bins) // self.bins_per_band  # [kept bins] band of each bin
        matrix = torch.zeros(n_bins, int(band[-1]) + 1, dtype=torch.float64)
        matrix[torch.arange(n_bins), band] = 1.0
        return matrix / matrix.sum(0)

    def frequencies_hz(self) -> Tensor:
        """``[F]`` the frequencies of the features per channel (Hz): of the bins kept, or, with
        ``bins_per_band > 1``, the mean frequency of each band's bins."""
        freqs = torch.fft.rfftfreq(self.window_length, d=1.0 / self.sample_rate_hz,
                                   dtype=torch.float64)[self.bin_mask()]
        if self.bins_per_band == 1:
            return freqs
        return freqs @ self.band_matrix()


class SpectrumTransform(Transform):
    """Streaming high-pass + notch, then a Hann-windowed rfft magnitude, as a TorchRL Transform.

    Reads ``in_key`` (``[*batch, C, T]`` float) and writes ``out_key`` (``[*batch, channels,
    F]`` float32, or ``[*batch, channels * F]`` with ``flatten``). The filter state of each
    batch element (``filter_state``, ``[*batch, channels, S]`` float64, and ``fresh``,
    ``[*batch]`` bool) lives in buffers: it carries from one window to the next, is cleared
    for the elements a (partial) reset names (kept with ``stream_across_resets``), and follows
    ``state_dict``. The state takes its batch shape from the first windows it sees (or a full
    reset).

    Two optional keys of the env's outputs (both off by default):

    - ``lead_key``: at a reset, the samples the sensor recorded before the reset's window
      (``[*batch, C, L]``, e.g. the finger's positioning): filtered first, so that the stream
      has no gap, and removed from the output (the env writes it only at resets, outside its
      observation spec);
    - ``valid_key``: a ``[*batch]`` (or ``[*batch, 1]``) bool, False for a lost window: its
      spectrum is NaN and its element's stream starts afresh with the next window (its
      continuity is broken).

    The IIR runs in torch as block matrix products (see :mod:`tactile_rl.transforms.iir`),
    exact to float64 rounding against ``scipy.signal.sosfilt`` over the whole stream.

    Outside an env, calling the transform on a tensordict (``forward``) or :meth:`spectrum`
    on a tensor advances the stream like an env step; :meth:`reset_state` clears it.

    Args:
        config: The parameters (default: the paper's finger, all 16 channels kept).
        in_key: Key of the raw windows.
        out_key: Key of the spectrum.
        lead_key: Key of the samples before a reset's window (see above); None: none.
        valid_key: Key of the windows' validity (see above); None: every window is valid.

    Examples:
        >>> transform = SpectrumTransform(SpectrumConfig(channels=(0, 5, 9)))
        >>> transform.spectrum(torch.randn(2, 16, 125)).shape
        torch.Size([2, 3, 63])
    """

    filter_state: Tensor  # [*batch, channels, S] float64
    fresh: Tensor  # [*batch] bool: the next window starts this element's stream

    def __init__(self, config: SpectrumConfig | None = None, *, in_key: str = "mems",
                 out_key: str = "spectrum", lead_key: str | None = None,
                 valid_key: str | None = None, **options: Any) -> None:
        super().__init__(in_keys=[in_key], out_keys=[out_key])
        self.lead_key = lead_key
        self.valid_key = valid_key
        known = {f.name for f in fields(SpectrumConfig)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise TypeError(f"SpectrumTransform got unknown option(s) {', '.join(unknown)}; "
                            f"the options are SpectrumConfig's: {', '.join(sorted(known))}")
        if config is None:
            config = SpectrumConfig(**options)
        elif options:
            config = replace(config, **options)
        self.config = config
        cfg = self.config
        self.iir = BlockSosFilter(design_filter_sos(
            cfg.sample_rate_hz, highpass_hz=cfg.highpass_hz, highpass_order=cfg.highpass_order,
            notch_hz=cfg.notch_hz, notch_q=cfg.notch_q))
        self.register_buffer("channel_index", torch.tensor(cfg.selected, dtype=torch.long),
                             persistent=False)
        self.register_buffer("bins", cfg.bin_mask().nonzero().squeeze(-1), persistent=False)
        window = torch.hann_window(cfg.window_length, periodic=True, dtype=torch.float64)
        # Amplitude scale: one-sided spectrum (x2 except DC and Nyquist) over the coherent gain.
        scale = torch.full((cfg.window_length // 2 + 1,), 2.0 / float(window.sum()),
                           dtype=torch.float64)
        scale[0] /= 2.0
        if cfg.window_length % 2 == 0:
            scale[-1] /= 2.0
        self.register_buffer("window", window, persistent=False)
        self.register_buffer("scale", scale[self.bins], persistent=False)
        self.register_buffer("bands", cfg.band_matrix().to(torch.float64), persistent=False)
        self._all_channels = cfg.selected == tuple(range(cfg.num_channels))
        self._all_bins = self.bins.numel() == cfg.window_length // 2 + 1
        n_selected = len(cfg.selected)
        self.register_buffer("filter_state",
                             torch.zeros(0, n_selected, self.iir.num_states, dtype=torch.float64))
        self.register_buffer("fresh", torch.ones(0, dtype=torch.bool))

    @property
    def num_bins(self) -> int:
        """F, the features per channel: the bins kept, or their bands (``bins_per_band``)."""
        return int(self.bands.shape[1])

    @property
    def num_features(self) -> int:
        """Channels x bins: the length of a flattened spectrum (an abstractor's input)."""
        return len(self.config.selected) * self.num_bins

    def output_shape(self) -> tuple[int, ...]:
        """The per-window shape of the output (after the batch dims)."""
        channels = len(self.config.selected)
        return (self.num_features,) if self.config.flatten else (channels, self.num_bins)

    # --- the stream state -------------------------------------------------------------------

    def _allocate(self, batch_shape: torch.Size) -> None:
        shape = (*batch_shape, len(self.config.selected), self.iir.num_states)
        self.filter_state = torch.zeros(shape, dtype=torch.float64, device=self.fresh.device)
        self.fresh = torch.ones(batch_shape, dtype=torch.bool, device=self.fresh.device)

    def reset_state(self, mask: Tensor | None = None) -> None:
        """Clear the filter state of every element, or of those where ``mask`` is True.

        Args:
            mask: ``[*batch]`` or ``[*batch, 1]`` bool, or None for all elements.
        """
        if mask is None:
            self.filter_state.zero_()
            self.fresh.fill_(True)
            return
        mask = mask.to(torch.bool)
        if mask.numel() != self.fresh.numel():
            if bool(self.fresh.all()):  # no stream is running: nothing to clear
                return
            raise ValueError(f"reset mask of shape {list(mask.shape)} does not match the "
                             f"running streams' batch shape {list(self.fresh.shape)}")
        mask = mask.reshape(self.fresh.shape)
        self.filter_state[mask] = 0.0
        self.fresh[mask] = True

    def _without_channel_axis(self, window: Tensor) -> bool:
        """Whether ``window`` is a one-channel sensor's ``[*batch, T]`` (no channel axis)."""
        cfg = self.config
        return (cfg.num_channels == 1 and window.dim() >= 1
                and window.shape[-1] == cfg.window_length
                and (window.dim() == 1 or window.shape[-2] != 1))

    def _check_window(self, window: Tensor) -> None:
        cfg = self.config
        if not isinstance(window, Tensor):
            raise TypeError(f"{self.in_keys[0]!r} windows must be a torch.Tensor, got "
                            f"{type(window).__name__}")
        if window.dim() < 2 or tuple(window.shape[-2:]) != (cfg.num_channels, cfg.window_length):
            one_channel = " (or [*batch, T] for one channel)" if cfg.num_channels == 1 else ""
            raise ValueError(
                f"{self.in_keys[0]!r} windows must have shape [*batch, {cfg.num_channels}, "
                f"{cfg.window_length}] (channels, samples{one_channel}; at "
                f"{cfg.sample_rate_hz:g} Hz), got {list(window.shape)}")
        batch_shape = window.shape[:-2]
        if self.fresh.shape != batch_shape:
            if not bool(self.fresh.all()):
                raise ValueError(
                    f"windows of batch shape {list(batch_shape)} arrived while streams of "
                    f"batch shape {list(self.fresh.shape)} are running; reset the env (or call "
                    f"reset_state()) before changing the batch. Each batch element is one "
                    f"stream advancing in lock step; for recordings of different lengths use "
                    f"recording_spectra(signal), one recording at a time")
            self._allocate(batch_shape)

    def filter(self, window: Tensor) -> Tensor:
        """Filter the selected channels of ``window`` ``[*batch, C, T]`` as the stream's next part.

        Returns:
            ``[*batch, channels, T]`` float64, the filtered signal; the state advances.
        """
        if self._without_channel_axis(window):
            return self.filter(window.unsqueeze(-2)).squeeze(-2)
        self._check_window(window)
        if self._all_channels:
            x = window.to(torch.float64)  # [*B, C, T]
        else:
            x = window.index_select(-2, self.channel_index).to(torch.float64)  # [*B, ch, T]
        if self.iir.is_identity:
            self.fresh.fill_(False)
            return x
        state = self.filter_state
        if bool(self.fresh.any()):
            start = (self.iir.steady_state(x[..., 0]) if self.config.initial_state == "steady"
                     else torch.zeros_like(state))
            state = torch.where(self.fresh[..., None, None], start, state)
        y, next_state = self.iir(x, state)
        self.filter_state = next_state
        self.fresh = torch.zeros_like(self.fresh)
        return y

    def spectrum(self, window: Tensor) -> Tensor:
        """The spectrum of the stream's next window (the state advances).

        The fast path outside an env (no TensorDict). Each batch element is its own stream:
        the windows of *one* recording are consecutive calls, not a batch (for a whole
        recording use :meth:`recording_spectra`).

        Args:
            window: ``[*batch, C, T]`` raw samples (``[*batch, T]`` for a one-channel sensor).

        Returns:
            ``[*batch, channels, F]`` (or ``[*batch, channels * F]``) float32 dB, or amplitudes
            with ``log=False``; without the channel axis for a ``[*batch, T]`` input.
        """
        if self._without_channel_axis(window):
            return self.spectrum(window.unsqueeze(-2)).squeeze(-2)
        one_thread_for_small_work(window.numel())
        return self._features(self.filter(window))

    def _features(self, y: Tensor) -> Tensor:
        """Filtered ``[*B, ch, T]`` float64 -> the spectrum features (Hann, rfft, bands, dB)."""
        coefficients = torch.fft.rfft(y * self.window, dim=-1)  # [*B, ch, T // 2 + 1] complex
        if not self._all_bins:
            coefficients = coefficients.index_select(-1, self.bins)  # [*B, ch, F]
        # |c| as sqrt(re^2 + im^2): complex abs() is an overflow-safe hypot, 5x slower here.
        spectrum = (coefficients.real.square() + coefficients.imag.square()).sqrt_()
        spectrum = spectrum.mul_(self.scale)
        if self.config.bins_per_band > 1:
            spectrum = spectrum @ self.bands  # [*B, ch, bands]
        if self.config.log:
            spectrum = 20.0 * torch.log10(spectrum.clamp_min(self.config.log_floor))
        spectrum = spectrum.to(torch.float32)
        if self.config.flatten:
            spectrum = spectrum.flatten(-2)
        return spectrum

    def recording_spectra(self, signal: Tensor) -> Tensor:
        """The spectra of one whole recording as a new stream: ``[windows, ...]``.

        Starts a fresh stream (the filter state of earlier windows or recordings is not
        used, and the transform's own running streams are left as they were), filters the
        recording in one pass and cuts it into consecutive windows of ``window_length``
        samples; the samples after the last whole window are dropped. The result equals
        calling :meth:`spectrum` window after window from a fresh state (to float64
        rounding), several times faster.

        Args:
            signal: ``[C, S]`` samples (``[S]`` for a one-channel sensor), S >= T.

        Returns:
            ``[S // T, channels, F]`` (``[S // T, channels * F]`` with ``flatten``; no channel
            axis for an ``[S]`` input) float32.
        """
        cfg = self.config
        squeeze = cfg.num_channels == 1 and signal.dim() == 1
        if squeeze:
            signal = signal[None]
        if signal.dim() != 2 or signal.shape[0] != cfg.num_channels:
            raise ValueError(f"a recording must have shape [{cfg.num_channels} channels, "
                             f"samples], got {list(signal.shape)}")
        n_windows = signal.shape[1] // cfg.window_length
        if n_windows < 1:
            raise ValueError(
                f"a recording of {signal.shape[1]} samples is shorter than one window of "
                f"{cfg.window_length} samples ({cfg.window_length / cfg.sample_rate_hz:g} s "
                f"at {cfg.sample_rate_hz:g} Hz)")
        x = signal[:, :n_windows * cfg.window_length].to(torch.float64)
        if not self._all_channels:
            x = x.index_select(0, self.channel_index)  # [ch, S]
        one_thread_for_small_work(x.numel())
        if not self.iir.is_identity:
            start = (self.iir.steady_state(x[:, 0]) if cfg.initial_state == "steady"
                     else torch.zeros(x.shape[0], self.iir.num_states, dtype=torch.float64))
            x, _ = self.iir(x, start)
        windows = x.reshape(x.shape[0], n_windows, cfg.window_length).transpose(0, 1)
        spectra = self._features(windows)  # [W, ch, F] or [W, ch * F]
        return spectra.squeeze(-2) if squeeze and not cfg.flatten else spectra

    # --- the TorchRL Transform hooks --------------------------------------------------------

    def _apply_transform(self, obs: Tensor) -> Tensor:
        return self.spectrum(obs)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Transform ``in_key`` of a TensorDict outside an env (the stream advances)."""
        if not isinstance(tensordict, TensorDictBase):
            raise TypeError(
                f"{type(self).__name__}(...) takes a TensorDict holding {self.in_keys[0]!r}; "
                f"for a plain tensor call transform.spectrum(window) (the fast path), or "
                f"transform.recording_spectra(signal) for a whole recording")
        return super().forward(tensordict)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        """The spectrum of ``in_key`` into ``out_key``; a window that ``valid_key`` marks lost
        gives NaN and restarts its element's stream."""
        window = next_tensordict.get(self.in_keys[0], None)
        if window is None:
            if self.missing_tolerance:
                return next_tensordict
            raise KeyError(f"{type(self).__name__} reads {self.in_keys[0]!r}, which the "
                           f"tensordict does not hold")
        spectrum = self.spectrum(window)
        if self.valid_key is not None:
            valid = next_tensordict.get(self.valid_key).reshape(self.fresh.shape)
            if not bool(valid.all()):
                lost = ~valid
                spectrum[lost] = math.nan
                self.fresh = self.fresh | lost
        next_tensordict.set(self.out_keys[0], spectrum)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
               ) -> TensorDictBase:
        """Start (or, with ``stream_across_resets``, continue) the stream of the elements being
        reset: filter their ``lead_key`` samples, then transform their first window.

        Elements not named by a partial reset keep their state: their entries in
        ``tensordict_reset`` are not new windows (the env keeps their current observation),
        so their filter must not advance.
        """
        lead = (tensordict_reset.pop(self.lead_key, None) if self.lead_key is not None
                else None)
        window = tensordict_reset.get(self.in_keys[0], None)
        if window is None:
            return tensordict_reset
        batch_shape = window.shape[:-2]
        mask = self._reset_mask(tensordict, batch_shape)
        continuing = self.config.stream_across_resets and self.fresh.shape == batch_shape
        partial = mask is not None and not bool(mask.all()) and self.fresh.shape == batch_shape
        if not partial:
            if not continuing:
                self._allocate(batch_shape)
            if lead is not None:
                self.filter(lead)
            return self._call(tensordict_reset)
        assert mask is not None
        kept_state, kept_fresh = self.filter_state.clone(), self.fresh.clone()
        if not continuing:
            self.reset_state(mask)
        if lead is not None:
            self.filter(lead)
        tensordict_reset = self._call(tensordict_reset)
        self.filter_state = torch.where(mask[..., None, None], self.filter_state, kept_state)
        self.fresh = torch.where(mask, self.fresh, kept_fresh)
        return tensordict_reset

    def _reset_mask(self, tensordict: TensorDictBase | None, batch_shape: torch.Size
                    ) -> Tensor | None:
        """``[*batch]`` bool of the elements being reset, or None for a full reset."""
        if tensordict is None:
            return None
        parent = self.parent
        reset_keys = list(parent.reset_keys) if parent is not None else ["_reset"]
        for key in reset_keys:
            reset = tensordict.get(key, None)
            if reset is not None:
                reset = reset.to(torch.bool)
                if reset.dim() > len(batch_shape):
                    reset = reset.flatten(len(batch_shape)).any(-1)
                return reset.reshape(batch_shape)
        return None

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        if not isinstance(observation_spec, Composite):
            raise TypeError(f"{type(self).__name__} needs a Composite observation spec, "
                            f"got {type(observation_spec).__name__}")
        in_key, out_key = self.in_keys[0], self.out_keys[0]
        if in_key not in observation_spec.keys(True):
            raise KeyError(f"{type(self).__name__} reads {in_key!r}, which the env's "
                           f"observation spec does not have")
        in_spec = observation_spec[in_key]
        cfg = self.config
        if tuple(in_spec.shape[-2:]) != (cfg.num_channels, cfg.window_length):
            raise ValueError(
                f"the env's {in_key!r} has shape {list(in_spec.shape)}, but the transform "
                f"expects [*batch, {cfg.num_channels}, {cfg.window_length}]: set num_channels "
                f"and window_length in SpectrumConfig to match")
        observation_spec[out_key] = Unbounded(
            shape=(*in_spec.shape[:-2], *self.output_shape()), dtype=torch.float32,
            device=in_spec.device)
        return observation_spec

    # --- checkpoints ------------------------------------------------------------------------

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys,
                              unexpected_keys, error_msgs):
        # The stream buffers take the batch shape of the checkpoint.
        for name in ("filter_state", "fresh"):
            saved = state_dict.get(prefix + name)
            if saved is not None and saved.shape != getattr(self, name).shape:
                setattr(self, name, torch.empty_like(saved, device=getattr(self, name).device))
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys,
                                      unexpected_keys, error_msgs)

    def __repr__(self) -> str:
        cfg = self.config
        return (f"{type(self).__name__}(in_keys={self.in_keys}, out_keys={self.out_keys}, "
                f"fs={cfg.sample_rate_hz:g} Hz, T={cfg.window_length}, channels={cfg.selected}, "
                f"bins={self.num_bins}, log={cfg.log})")
