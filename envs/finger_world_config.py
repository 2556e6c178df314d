"""The simulated finger's world configuration, in a module of the standard library alone:
the command line builds ``explore``'s finger options from it without importing torch or the
simulation. What is made from it (the simulation's configuration, the calibration recording,
the observer) is in :mod:`tactile_rl.envs.finger_world`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from tactile_rl.envs.finger.primitive_ramps import check_primitive_ramps
from tactile_rl.envs.finger.surface_names import surface_name


@dataclass(frozen=True)
class FingerWorldConfig:
    """The finger exploration's world: surface, primitives, spectrum and calibration recording."""

    surface: str = "coarse_textile"
    """Surface on the platform: grating320, grating480, paper, fine-textile, coarse-textile
    (underscores or hyphens)."""
    mcp_step_rad: float = 0.3
    """How far a primitive ramps the MCP servo target."""
    tension_step_n: float = 5.0
    """How far a primitive ramps the tendon tension."""
    anti_windup_rad: float = 0.03
    """Before each primitive the MCP target is clipped to the actual angle +- this."""
    channels: tuple[int, ...] = ()
    """MEMS channels kept by hand; empty: the n_channels best from the calibration recording."""
    n_channels: int = 3
    """Channels chosen automatically (the paper: its 3 best)."""
    calibration_repetitions: int = 20
    """Scripted repetitions of each movement in the calibration recording."""
    calibration_seed: int = 0
    """Seed of the calibration recording."""
    log_spectrum: bool = True
    """Cluster dB spectra (20 log10 of the amplitude) rather than amplitudes."""

    SIMULATION_FIELDS: ClassVar[tuple[str, ...]] = ("mcp_step_rad", "tension_step_n",
                                                    "anti_windup_rad")
    """The fields only the simulated finger uses (the real one's primitives are set by the
    motors' current limits, :class:`tactile_rl.envs.hardware.env.HardwareConfig`)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "surface", surface_name(self.surface))
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        bad = [c for c in self.channels if not 0 <= c < 16]
        if bad:
            raise ValueError(f"channels must be MEMS channels 0..15, got {bad}")
        if len(set(self.channels)) != len(self.channels):
            raise ValueError(f"channels must not repeat, got {list(self.channels)}")
        if int(self.n_channels) != self.n_channels or not 1 <= self.n_channels <= 16:
            raise ValueError(f"n_channels must be an integer in [1, 16], got {self.n_channels!r}")
        if int(self.calibration_repetitions) != self.calibration_repetitions or \
                self.calibration_repetitions < 1:
            raise ValueError(f"calibration_repetitions must be an integer >= 1, got "
                             f"{self.calibration_repetitions!r}")
        check_primitive_ramps(self.mcp_step_rad, self.tension_step_n, self.anti_windup_rad)
