"""Choosing the MEMS channels to keep from a calibration recording (paper section 3.2.1).

The paper kept "the three best performing channels selected from visual inspection": some
channels read less consistently (position relative to the fingerprint ridges, silicone stuck
in the sensor, wear, 50 Hz pick-up). This module makes that choice automatic and repeatable.

Criterion (signal-to-noise ratio in the contact band): record the stream once while the
finger touches or slides over a surface (``contact``) and once while it moves freely
(``no_contact``). Cut both into the transform's windows and take each channel's mean power
over the bins of ``quality_band_hz`` of the *filtered* spectrum (the same high-pass, notch and
Hann window as :class:`~tactile_rl.transforms.spectrum.SpectrumTransform`, so mains hum and
offsets do not count). The quality of a channel is::

    quality_db = 10 log10(mean contact-band power in contact / the same in no contact)

A channel that carries the contact signal well scores high; a dead channel (no power in
contact) scores -inf; a channel dominated by its own noise scores near 0 dB. The
``num_selected`` best are kept (ties go to the lower index), returned in increasing index
order.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import Tensor

from tactile_rl.transforms.spectrum import SpectrumConfig, SpectrumTransform

DEFAULT_QUALITY_BAND_HZ = (1.0, 150.0)
"""Where contact shows (the paper's spectra: pressure changes below 10 Hz, texture lines
between 12 and 55 Hz) and the high-pass has passed; the 50 Hz notch bins count as well, but
the notch has removed the mains there."""


def _band_power(recording: Tensor, config: SpectrumConfig, name: str) -> Tensor:
    """``[C]`` mean power per channel over the windows of ``recording`` ``[C, N]``."""
    if recording.dim() != 2 or recording.shape[0] != config.num_channels:
        raise ValueError(f"{name} must have shape [{config.num_channels} channels, samples], "
                         f"got {list(recording.shape)}")
    n_windows = recording.shape[1] // config.window_length
    if n_windows < 1:
        raise ValueError(f"{name} must hold at least one window of {config.window_length} "
                         f"samples, got {recording.shape[1]}")
    transform = SpectrumTransform(config)
    windows = recording[:, :n_windows * config.window_length].reshape(
        config.num_channels, n_windows, config.window_length).transpose(0, 1)  # [W, C, T]
    power = torch.zeros(config.num_channels, dtype=torch.float64)
    for window in windows:  # one stream, window after window
        power += transform.spectrum(window).to(torch.float64).pow(2).mean(-1)
    return power / n_windows


def channel_quality_db(contact: Tensor, no_contact: Tensor,
                       config: SpectrumConfig | None = None,
                       quality_band_hz: tuple[float, float] = DEFAULT_QUALITY_BAND_HZ) -> Tensor:
    """The contact-band signal-to-noise ratio of every channel (dB; see the module docstring).

    Args:
        contact: ``[C, N]`` raw samples recorded during contact (N >= one window).
        no_contact: ``[C, M]`` raw samples recorded during free movement.
        config: The spectrum parameters (its ``channels``, ``band_hz``, ``log`` and
            ``flatten`` are ignored: every channel is scored on ``quality_band_hz``).
        quality_band_hz: The band whose power is compared (Hz).

    Returns:
        ``[C]`` float64 quality in dB (-inf for a channel with no power in contact).
    """
    base = config if config is not None else SpectrumConfig()
    scoring = dataclasses.replace(base, channels=None, band_hz=quality_band_hz, log=False,
                                  flatten=False)
    signal = _band_power(contact, scoring, "contact")
    noise = _band_power(no_contact, scoring, "no_contact")
    tiny = torch.finfo(torch.float64).tiny
    quality = 10.0 * torch.log10(signal.clamp_min(tiny) / noise.clamp_min(tiny))
    return torch.where(signal > 0.0, quality, torch.full_like(quality, -torch.inf))


def select_channels(contact: Tensor, no_contact: Tensor, config: SpectrumConfig | None = None,
                    num_selected: int = 3,
                    quality_band_hz: tuple[float, float] = DEFAULT_QUALITY_BAND_HZ,
                    ) -> tuple[int, ...]:
    """The ``num_selected`` channels of best contact-band quality, in increasing index order.

    Use the result as ``SpectrumConfig(channels=...)``.

    Args:
        contact, no_contact, config, quality_band_hz: As in :func:`channel_quality_db`.
        num_selected: How many channels to keep (the paper: 3).

    Examples:
        >>> contact, free = torch.randn(16, 3800), torch.randn(16, 3800)
        >>> contact[[2, 7, 11]] *= 10.0
        >>> select_channels(contact, free)
        (2, 7, 11)
    """
    base = config if config is not None else SpectrumConfig()
    if int(num_selected) != num_selected or not 1 <= num_selected <= base.num_channels:
        raise ValueError(f"num_selected must be an integer in [1, {base.num_channels}], "
                         f"got {num_selected!r}")
    quality = channel_quality_db(contact, no_contact, base, quality_band_hz)
    order = torch.sort(-quality, stable=True).indices  # best first; ties to the lower index
    return tuple(sorted(int(c) for c in order[:num_selected]))
