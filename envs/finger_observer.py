"""The finger's MEMS windows as the abstractor sees them, shared by the simulated and the real
finger (paper section 3.2.1, docs/design.md#signal-pipeline).

:class:`FingerObserver` puts a finger env (simulated or real) into a TorchRL
``TransformedEnv`` whose :class:`~tactile_rl.transforms.SpectrumTransform` turns each step's
[16, 125] MEMS window into the flattened spectrum the abstractor clusters, on the selected
channels. Its 0.5 Hz high-pass and 50 Hz notch run as one stream over the whole session: the
filter state carries across the agent's episode restarts (``stream_across_resets``) and the
positioning at an episode start runs through it too (the env's ``positioning`` key, the
transform's ``lead_key``), as on the platform, where the sensor runs on between episodes.

The channels are chosen from a scripted calibration recording
(:mod:`tactile_rl.envs.finger.scripted`):
the ``n_channels`` best by contact-band SNR, contact = the tap and slide windows, no contact =
the free windows (unless given by hand). The same recording gives the reference spectrum of
each scripted movement class (free, tap, slide), used to name the inSkills by their nearest
class.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor
from torchrl.envs import EnvBase, TransformedEnv

from tactile_rl.envs.finger.scripted import MOVEMENTS, Recording
from tactile_rl.transforms.channel_selection import select_channels
from tactile_rl.transforms.spectrum import SpectrumConfig, SpectrumTransform


def _joined(recording: Recording, labels: tuple[int, ...]) -> Tensor:
    windows = recording.mems[np.isin(recording.label, labels)]
    return torch.from_numpy(np.concatenate(list(windows), axis=1)).to(torch.float64)


def choose_channels(recording: Recording, n_channels: int = 3) -> tuple[int, ...]:
    """The ``n_channels`` best channels of a scripted recording (contact = tap and slide
    windows, no contact = free windows), in increasing index order."""
    tap, slide, free = (MOVEMENTS.index(m) for m in ("tap", "slide", "free"))
    return select_channels(_joined(recording, (tap, slide)), _joined(recording, (free,)),
                           num_selected=n_channels)


def stream_spectra(recording: Recording, config: SpectrumConfig) -> Tensor:
    """``[windows, D]`` float64, the flattened spectrum of every window of the recording, its
    whole stream run through one filter (as the world runs its own stream)."""
    transform = SpectrumTransform(config)
    return torch.stack([transform.spectrum(torch.from_numpy(w.astype(np.float64)))
                        for w in recording.mems]).flatten(1).to(torch.float64)


def reference_spectra(recording: Recording, config: SpectrumConfig) -> Tensor:
    """``[movements, D]`` float64, the mean flattened spectrum of each scripted movement class
    (``MOVEMENTS`` order), from :func:`stream_spectra`."""
    spectra = stream_spectra(recording, config)
    labels = torch.from_numpy(recording.label)
    return torch.stack([spectra[labels == j].mean(0) for j in range(len(MOVEMENTS))])


def nearest_movements(centres: Tensor, references: Tensor) -> tuple[list[str], Tensor]:
    """Each centre's nearest scripted movement class by Euclidean distance.

    Args:
        centres: ``[k, D]`` cluster centres (spectra).
        references: ``[movements, D]`` from :func:`reference_spectra`.

    Returns:
        The class names (``MOVEMENTS``) and the ``[k, movements]`` distances.
    """
    distances = torch.cdist(centres.to(torch.float64), references.to(torch.float64))
    return [MOVEMENTS[int(j)] for j in distances.argmin(-1)], distances


POSITIONING_KEY = "positioning"
"""The reset's key for the positioning's samples before its window (filtered, not observed)."""


class FingerObserver:
    """The channels and reference spectra of a finger world, and its spectrum transform.

    Args:
        recording: the scripted calibration recording (channels and reference spectra).
        channels: MEMS channels kept by hand; empty: the ``n_channels`` best of the recording.
        n_channels: channels chosen automatically.
        log_spectrum: dB spectra (20 log10 of the amplitude) rather than amplitudes.
    """

    def __init__(self, recording: Recording, channels: tuple[int, ...] = (), n_channels: int = 3,
                 log_spectrum: bool = True) -> None:
        self.channels = tuple(channels) or choose_channels(recording, n_channels)
        self.spectrum_config = SpectrumConfig(channels=self.channels, log=log_spectrum,
                                              flatten=True, stream_across_resets=True)
        self.movement_references = reference_spectra(recording, self.spectrum_config)  # [3, D]
        self.num_features = SpectrumTransform(self.spectrum_config).num_features

    def transformed(self, env: EnvBase, valid_key: str | None = None) -> TransformedEnv:
        """``env`` (a finger env whose resets write :data:`POSITIONING_KEY`) with the
        ``spectrum`` of its ``mems``; ``valid_key``: the env's window validity, if it has one."""
        if getattr(env, "positioning_key", None) != POSITIONING_KEY:
            raise ValueError(f"the finger env must write its positioning under "
                             f"positioning_key={POSITIONING_KEY!r} (the stream has no gap)")
        transform = SpectrumTransform(self.spectrum_config, lead_key=POSITIONING_KEY,
                                      valid_key=valid_key)
        return TransformedEnv(env, transform)

    def check_channels(self, channels: Any) -> None:
        """Refuse a checkpoint whose world used other channels."""
        saved = tuple(int(c) for c in channels)
        if saved != tuple(self.channels):
            raise ValueError(f"this checkpoint's world used MEMS channels {list(saved)}, this "
                             f"one {list(self.channels)}")
