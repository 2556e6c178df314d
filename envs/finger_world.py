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
scripted calibration recording on the same surface (:func:`observer`).

The world's ``state_dict`` holds everything needed to continue bit-exactly, as tensors and
plain values only (``torch.load(weights_only=True)`` reads it): the env's ``state_dict`` (the
physics, the sensor stream, the fault state and the generators as the env's extra state, the
filter state as the transform's buffers).
"""

from __future__ import annotations

from typing import Any

from tactile_rl.agent.torchrl_world import TorchRLWorld
from tactile_rl.envs.finger.env import SimulatedFingerEnv
from tactile_rl.envs.finger.scripted import Recording, record_scripted
from tactile_rl.envs.finger.simulation import FingerConfig, FingerSimulation
from tactile_rl.envs.finger_observer import POSITIONING_KEY, FingerObserver
from tactile_rl.envs.finger_world_config import FingerWorldConfig


def finger_config(config: FingerWorldConfig) -> FingerConfig:
    """The simulation's configuration of the world ``config``."""
    return FingerConfig(surface=config.surface, mcp_step_rad=config.mcp_step_rad,
                        tension_step_n=config.tension_step_n,
                        anti_windup_rad=config.anti_windup_rad)


def record_calibration_recording(config: FingerWorldConfig) -> Recording:
    """The scripted calibration recording on the world's surface, recorded now (the recording
    that chooses the channels and gives the reference spectra)."""
    return record_scripted(config.surface, config.calibration_repetitions,
                           seed=config.calibration_seed)


def observer(config: FingerWorldConfig, calibration_recording: Recording | None = None
             ) -> FingerObserver:
    """The channels, references and spectrum transform of a world on ``config``'s surface,
    from ``calibration_recording`` (default: recorded now with
    :func:`record_calibration_recording`)."""
    recording = (calibration_recording if calibration_recording is not None
                 else record_calibration_recording(config))
    if recording.surface != config.surface:
        raise ValueError(f"the calibration recording is of {recording.surface!r}, the world "
                         f"of {config.surface!r}")
    return FingerObserver(recording, config.channels, config.n_channels, config.log_spectrum)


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
        self.observer = observer(self.config, calibration_recording)
        self.finger_env = SimulatedFingerEnv(finger_config(self.config), seed=seed,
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
