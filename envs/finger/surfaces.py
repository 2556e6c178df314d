"""The five surface samples of the paper's section 2.2.3 as data: friction and height profile.

MuJoCo does not produce texture vibration from geometry (docs/design.md#mems-signal), so each
surface is a flat block in the physics with its friction, and a height profile h(x, y) that
only the sensor model sees. x runs along the sliding direction (the finger's plane), y across
it. Profiles are
sampled on a fine grid (``GRID_UM``) along x for each y the sensor rows sit at, from a fixed
per-surface seed: a surface is one physical sample, the same in every run.

- gratings 320 and 480 um: plastic ridges across x, rounded square waves;
- paper: a fine random texture (fibre-scale band-limited noise, no line);
- fine (0.6 mm) and coarse (1.2 mm) denim: twill weaves, quasi-periodic along x with jitter
  in yarn spacing and height, the twill's diagonal shifting the phase with y.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tactile_rl.envs.finger.surface_names import SURFACE_NAMES

FloatArray = NDArray[np.float64]
ProfileKind = Literal["grating", "random", "weave"]

GRID_UM = 2.0
"""Sampling step of the height profiles along x."""
LENGTH_MM = 140.0
"""Length of the sampled profile along x, from x = 0 (the surface block spans -10..130 mm)."""
ORIGIN_MM = -10.0
"""x of the profile's first sample."""


@dataclass(frozen=True)
class Surface:
    """One surface sample: its friction and the statistics of its height profile."""

    name: str
    """Name used to choose the surface (``SimulatedFingerEnv(surface=...)``)."""
    friction: float
    """Sliding friction coefficient against the fingertip's skin."""
    kind: ProfileKind
    """Profile family: ``grating`` (ridges), ``random`` (paper) or ``weave`` (textile)."""
    period_um: float
    """Spatial period of ridges or yarns (for ``random``: the correlation length)."""
    amplitude_um: float
    """Peak-to-valley height of ridges or yarns (for ``random``: the rms height)."""
    jitter: float = 0.0
    """Relative random variation of yarn spacing and height (``weave`` only)."""
    seed: int = 0
    """Seed of this sample's profile."""

    def profile(self, y_mm: float) -> FloatArray:
        """The height profile (um) along x at the given y, on the grid of ``grid_x_mm()``."""
        return _profile(self, float(y_mm))


def grid_x_mm() -> FloatArray:
    """[n] the x positions (mm) the profiles are sampled at."""
    n = round(LENGTH_MM * 1000.0 / GRID_UM)
    return ORIGIN_MM + np.arange(n, dtype=np.float64) * (GRID_UM / 1000.0)


def _grating(surface: Surface, x_um: FloatArray) -> FloatArray:
    # A square wave with rounded edges: tanh of a sine, normalised to the peak-to-valley.
    sharpness = 3.0
    sine = np.sin(2.0 * np.pi * x_um / surface.period_um)
    return 0.5 * surface.amplitude_um * np.tanh(sharpness * sine) / np.tanh(sharpness)


def _random(surface: Surface, x_um: FloatArray, rng: np.random.Generator) -> FloatArray:
    # Paper: fibre-scale roughness only. White noise band-passed by a difference of Gaussians
    # (the correlation length minus 4x it), so there is no long-wavelength waviness, no line.
    noise = rng.standard_normal(x_um.size)

    def smooth(sigma_um: float) -> FloatArray:
        sigma = sigma_um / GRID_UM
        half = int(4 * sigma)
        kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
        return np.convolve(noise, kernel / kernel.sum(), mode="same")

    rough = smooth(surface.period_um) - smooth(4.0 * surface.period_um)
    return surface.amplitude_um * rough / rough.std()


def _weave(surface: Surface, x_um: FloatArray, y_um: float,
           rng: np.random.Generator) -> FloatArray:
    # Yarn crossings along x: each period has its own length and height (jitter); within a
    # period the yarn is a raised cosine bump. The twill's diagonal shifts the phase with y.
    n_periods = int(x_um[-1] / surface.period_um * 1.2) + 4
    lengths = surface.period_um * (1.0 + surface.jitter * rng.standard_normal(n_periods))
    lengths = np.clip(lengths, 0.5 * surface.period_um, 1.5 * surface.period_um)
    heights = surface.amplitude_um * (1.0 + surface.jitter * rng.standard_normal(n_periods))
    edges = np.concatenate([[0.0], np.cumsum(lengths)]) - surface.period_um
    shifted = x_um + y_um  # 45 degree twill
    index = np.clip(np.searchsorted(edges, shifted, side="right") - 1, 0, n_periods - 1)
    phase = (shifted - edges[index]) / lengths[index]
    return heights[index] * 0.5 * (1.0 - np.cos(2.0 * np.pi * phase)) ** 1.5 / 2.0 ** 0.5


_CACHE: dict[tuple[str, float], FloatArray] = {}


def _profile(surface: Surface, y_mm: float) -> FloatArray:
    key = (surface.name, round(y_mm, 6))
    if key not in _CACHE:
        x_um = (grid_x_mm() - ORIGIN_MM) * 1000.0
        rng = np.random.default_rng([surface.seed, round(y_mm * 1000.0) % (2**31)])
        if surface.kind == "grating":
            h = _grating(surface, x_um)
        elif surface.kind == "random":
            h = _random(surface, x_um, rng)
        else:
            h = _weave(surface, x_um, y_mm * 1000.0, rng)
        _CACHE[key] = h - h.mean()
    return _CACHE[key]


SURFACES: dict[str, Surface] = {
    s.name: s for s in (
        Surface("grating320", friction=0.35, kind="grating", period_um=320.0,
                amplitude_um=100.0, seed=1),
        Surface("grating480", friction=0.35, kind="grating", period_um=480.0,
                amplitude_um=100.0, seed=2),
        Surface("paper", friction=0.4, kind="random", period_um=30.0, amplitude_um=4.0,
                seed=3),
        Surface("fine_textile", friction=0.45, kind="weave", period_um=600.0,
                amplitude_um=220.0, jitter=0.06, seed=4),
        Surface("coarse_textile", friction=0.5, kind="weave", period_um=1200.0,
                amplitude_um=160.0, jitter=0.06, seed=5),
    )
}
"""The paper's five surfaces by name."""
if tuple(SURFACES) != SURFACE_NAMES:
    raise ImportError(f"SURFACE_NAMES {SURFACE_NAMES} do not name the surfaces {tuple(SURFACES)}")


def get_surface(name: str) -> Surface:
    """The surface called ``name``; a clear error lists the known names otherwise."""
    if name not in SURFACES:
        raise ValueError(f"unknown surface {name!r}; choose one of {', '.join(SURFACES)}")
    return SURFACES[name]
