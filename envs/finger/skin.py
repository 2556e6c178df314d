"""The fingertip's skin and MEMS array geometry (paper section 2.2.2), kept apart from physics.

Geometry is data with units. The array's frame: ``along`` runs along the distal phalanx
(towards the tip), ``across`` is the hinge axis (world y). The skin couples the surface to
the sensors in two ways:

- load: the pad's normal and shear force spread over a contact patch of radius
  ``a = contact_radius_mm_at_1n * (F / 1 N)^(1/3)`` (Hertz), and a sensor at distance r from
  the contact point carries the fraction ``exp(-r^2 / a^2)`` of it;
- texture: a sensor pin under the fingerprinted skin does not see the surface height h(x)
  at one point but a weighted sum over the skin around it: the skin spreads stress over a
  Gaussian of width ``skin_spread_um`` and the fingerprint ridges (``fingerprint_period_um``)
  concentrate it, ``K(u) = G(u) (1 + contrast cos(2 pi u / ridge period))``. ``K`` is a
  spatial band-pass with its peak near the ridge frequency (which favours the 320 and 480 um
  gratings, as Oddo et al. 2011 found for fingerprinted skin) plus the low-pass ``G``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactile_rl.envs.finger.surfaces import GRID_UM, Surface, grid_x_mm

FloatArray = NDArray[np.float64]


def _square_array() -> tuple[tuple[float, float], ...]:
    # 2x2 array, 16 channels over 22.3 mm^2: sensors ~2.4 mm apart.
    return ((-1.2, -1.2), (-1.2, 1.2), (1.2, -1.2), (1.2, 1.2))


@dataclass(frozen=True)
class MemsArrayGeometry:
    """Where the four MEMS sensors sit and how the skin couples them to the surface."""

    sensor_positions_mm: tuple[tuple[float, float], ...] = _square_array()
    """(along, across) offset of each sensor's pin from the array's centre."""
    contact_radius_mm_at_1n: float = 2.6
    """Radius of the pad's contact patch at a 1 N load (Hertz: grows as F^(1/3))."""
    skin_spread_um: float = 330.0
    """Width (sigma) over which the 770 um skin spreads surface stress to a pin."""
    fingerprint_period_um: float = 400.0
    """Distance between the fingerprint ridges."""
    fingerprint_contrast: float = 0.8
    """How strongly ridges concentrate stress (0: smooth skin)."""
    phalanx_coupling: float = 0.03
    """Fraction of a tip or nail contact force that reaches the sensors through the bone."""

    def __post_init__(self) -> None:
        if len(self.sensor_positions_mm) != 4:
            raise ValueError("sensor_positions_mm must hold the 4 sensors of the 2x2 array")
        for name in ("contact_radius_mm_at_1n", "skin_spread_um", "fingerprint_period_um"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.fingerprint_contrast <= 1.0:
            raise ValueError(
                f"fingerprint_contrast must be in [0, 1], got {self.fingerprint_contrast!r}")

    @property
    def n_sensors(self) -> int:
        return len(self.sensor_positions_mm)

    def kernel(self) -> FloatArray:
        """The skin's spatial kernel K(u) on the profile grid, normalised to sum 1."""
        sigma = self.skin_spread_um / GRID_UM
        half = int(4 * sigma)
        u_um = np.arange(-half, half + 1) * GRID_UM
        gauss = np.exp(-0.5 * (u_um / self.skin_spread_um) ** 2)
        ridges = 1.0 + self.fingerprint_contrast * np.cos(
            2.0 * np.pi * u_um / self.fingerprint_period_um)
        k = gauss * ridges
        return k / k.sum()


@dataclass(frozen=True)
class SkinTexture:
    """The skin-filtered height (um) and slope that each sensor row sees on one surface."""

    x_mm: FloatArray
    """[n] the grid along x."""
    height_um: FloatArray
    """[rows, n] skin-filtered height for each distinct ``across`` position."""
    slope: FloatArray
    """[rows, n] its derivative along x (um per um)."""
    row_of_sensor: tuple[int, ...]
    """Which row each sensor reads."""

    def at(self, sensor: int, x_mm: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Height (um) and slope under ``sensor`` at positions ``x_mm``."""
        row = self.row_of_sensor[sensor]
        height = np.interp(x_mm, self.x_mm, self.height_um[row])
        slope = np.interp(x_mm, self.x_mm, self.slope[row])
        return height, slope


def skin_texture(surface: Surface, geometry: MemsArrayGeometry) -> SkinTexture:
    """Filter the surface's profile through the skin kernel for each sensor row."""
    across = sorted({round(p[1], 6) for p in geometry.sensor_positions_mm})
    kernel = geometry.kernel()
    heights = []
    for y_mm in across:
        h = surface.profile(y_mm)
        heights.append(np.convolve(h, kernel[::-1], mode="same"))
    height = np.stack(heights)
    slope = np.gradient(height, GRID_UM, axis=1)
    rows = tuple(across.index(round(p[1], 6)) for p in geometry.sensor_positions_mm)
    return SkinTexture(grid_x_mm(), height, slope, rows)


def sensor_load_weights(
    sensor_pos_m: FloatArray, contact_pos_m: FloatArray, normal_n: FloatArray,
    geometry: MemsArrayGeometry,
) -> FloatArray:
    """Fraction of the pad's load that each sensor carries.

    Args:
        sensor_pos_m: [4, n, 3] the sensors' pins in the world.
        contact_pos_m: [n, 3] the pad's contact point.
        normal_n: [n] the pad's normal load.

    Returns:
        [4, n] weights in [0, 1], zero where there is no contact.
    """
    radius_m = geometry.contact_radius_mm_at_1n * 1e-3 * np.cbrt(np.maximum(normal_n, 1e-6))
    dist2 = ((sensor_pos_m - contact_pos_m[None]) ** 2).sum(-1)
    return np.where(normal_n[None] > 0, np.exp(-dist2 / radius_m[None] ** 2), 0.0)
