"""The simulated finger as the agent's inner loop sees it (``tactile_rl.agent.World``).

:class:`FingerWorld` is ``TorchRLWorld(TransformedEnv(SimulatedFingerEnv, SpectrumTransform))``
(docs/design.md#torchrl): each step runs one primitive of
:class:`~tactile_rl.envs.finger.env.SimulatedFingerEnv`
through TorchRL, and the transform turns its MEMS window into the ``spectrum`` the
abstractor clusters (paper section 3.2.1, docs/design.md#signal-pipeline; the real finger's world,
:mod:`tactile_rl.envs.hardware_world`, is built the same way by
:meth:`~tactile_rl.envs.finger_observer.FingerObserver.transformed`). The engine's state is the
env's
``state`` (the 6 x 6 encoder bins). The stream is never cut: the positioning at every episode
start runs through the filter too (its first window advances the filter, its last one is the
reset's observation) and the filter state carries across the resets, as on the platform,
where the sensor runs on between episodes. The channels and the reference spectra come from a
scripted calibration recording on the same surface (:meth:`FingerWorldConfig.observer`).

The world's ``state_dict`` holds everything needed to continue bit-exactly, as tensors and
plain values only (``torch.load(weights_only=True)`` reads it): the env's ``state_dict`` (the
physics, the sensor stream, the fault state and the generators as the env's extra state, the
filter state as the transform's buffers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from tactile_rl.envs.finger.env import SimulatedFingerEnv
from tactile_rl.envs.finger.scripted import Recording, record_scripted
from tactile_rl.envs.finger.simulation import FingerConfig, FingerSimulation
from tactile_rl.envs.finger.surfaces import SURFACES
from tactile_rl.envs.finger_observer import POSITIONING_KEY, FingerObserver

from tactile_rl.agent.torchrl_world import TorchRLWorld

SURFACE_ALIASES: dict[str, str] = {name.replace("_", "-"): name for name in SURFACES}
"""The issue's hyphenated surface names (``coarse-textile``) -> the simulation's names."""


def surface_name(name: str) -> str:
    """The simulation's name of a surface given either way (``coarse-textile`` or
    ``coarse_textile``); a clear error lists the known names otherwise."""
    resolved = SURFACE_ALIASES.get(name, name)
    if resolved not in SURFACES:
        raise ValueError(f"surface must be one of {', '.join(SURFACE_ALIASES)} (or with "
                         f"underscores); got {name!r}")
    return resolved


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
        self.finger_config()  # the simulation validates its own fields

    def finger_config(self) -> FingerConfig:
        """The simulation's configuration."""
        return FingerConfig(surface=self.surface, mcp_step_rad=self.mcp_step_rad,
                            tension_step_n=self.tension_step_n,
                            anti_windup_rad=self.anti_windup_rad)

    def calibration_recording(self) -> Recording:
        """The scripted calibration recording on this surface, recorded now (the recording
        that chooses the channels and gives the reference spectra)."""
        return record_scripted(self.surface, self.calibration_repetitions,
                               seed=self.calibration_seed)

    def observer(self, calibration_recording: Recording | None = None) -> FingerObserver:
        """The channels, references and spectrum transform of a world on this surface, from
        ``calibration_recording`` (default: recorded now with
        :meth:`calibration_recording`)."""
        recording = (calibration_recording if calibration_recording is not None
                     else self.calibration_recording())
        if recording.surface != self.surface:
            raise ValueError(f"the calibration recording is of {recording.surface!r}, the world "
                             f"of {self.surface!r}")
        return FingerObserver(recording, self.channels, self.n_channels, self.log_spectrum)


class FingerWorld(TorchRLWorld):
    """One simulated finger (B = 1) for :class:`tactile_rl.agent.CuriousAgent`: a
    :class:`~tactile_rl.agent.torchrl_world.TorchRLWorld` over the spectrum-transformed
    :class:`~tactile_rl.envs.finger.env.SimulatedFingerEnv`.

    Args:
        config: the world's configuration.
        seed: seed of the simulation (start positions, faults, sensor noise).
        calibration_recording: the scripted recording that chooses the channels and gives
            the reference spectra (default: recorded now from ``config``).
    """

    def __init__(self, config: FingerWorldConfig | None = None, seed: int = 0,
                 calibration_recording: Recording | None = None) -> None:
        self.config = config if config is not None else FingerWorldConfig()
        self.observer = self.config.observer(calibration_recording)
        self.finger_env = SimulatedFingerEnv(self.config.finger_config(), seed=seed,
                                             positioning_key=POSITIONING_KEY)
        super().__init__(self.observer.transformed(self.finger_env), state_key="state",
                         observation_keys=("spectrum",), step_keys=())
        self.channels = self.observer.channels
        self.spectrum_config = self.observer.spectrum_config
        self.movement_references = self.observer.movement_references  # [movements, D]
        self.num_features = self.observer.num_features

    @property
    def simulation(self) -> FingerSimulation:
        """The simulation the env steps."""
        return self.finger_env.simulation

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "channels": list(self.channels)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if "env" not in state:
            raise ValueError("this checkpoint's finger world state is of the format before the "
                             "finger went through TorchRL (it has no 'env' entry); it cannot "
                             "be resumed by this version")
        self.observer.check_channels(state["channels"])
        super().load_state_dict(state)
