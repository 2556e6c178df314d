"""The real finger (or its emulator) as the agent's inner loop sees it (``tactile_rl.agent.World``).

:class:`HardwareFingerWorld` is ``TorchRLWorld(TransformedEnv(FingerHardwareEnv,
SpectrumTransform))``, built by the same
:meth:`~tactile_rl.envs.finger_observer.FingerObserver.transformed` as the simulated finger's world
(:class:`~tactile_rl.envs.finger_world.FingerWorld`): the same channel choice, streaming filter and
spectrum. The positioning at every episode start runs through the filter too (all but its
last window advance the filter, the last one is the reset's observation).

Resume: the physical world cannot be put back where it was, so :meth:`state_dict` holds only
what belongs to the learner's side of the world: the generator of the episode-start positions,
the channels and the encoder calibration. A resumed run repositions the finger at the next
episode's start (drawn from the restored generator) and starts the sensor stream's filter
afresh, as at the start of any session.

Lost windows: a step whose MEMS window the receiver marked invalid (``window_valid`` False)
gives a :class:`~tactile_rl.agent.world.WorldStep` with ``valid`` False: its RL state is the
real one (the primitive was executed), its spectrum is NaN and must not be used. The stream's
filter restarts after it (its continuity is broken), as at a session start: both are the
transform's ``valid_key`` rule. The world counts such steps and resets (``windows_lost``, a
column of the run's ``metrics.csv``).

Faults: the env's (module :mod:`tactile_rl.envs.hardware.env`) come out of the world's ``reset`` and
``step`` unchanged, through TorchRL.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np

from tactile_rl.agent.torchrl_world import TorchRLWorld
from tactile_rl.agent.world import WorldStep, check_one_member
from tactile_rl.envs.finger.scripted import Recording
from tactile_rl.envs.finger_observer import POSITIONING_KEY
from tactile_rl.envs.finger_world import observer
from tactile_rl.envs.finger_world_config import FingerWorldConfig
from tactile_rl.envs.hardware.calibration import EncoderCalibration
from tactile_rl.envs.hardware.env import FingerHardwareEnv, HardwareConfig
from tactile_rl.envs.hardware.link import HardwareLink, RetryPolicy, parse_chid_map, parse_host_port

VALID_KEY = "window_valid"
"""The hardware env's window validity (False: a lost window)."""

LOG = logging.getLogger(__name__)


def hardware_config(link: HardwareLink) -> HardwareConfig:
    """The env's configuration: its defaults with ``link``'s timeouts and retries."""
    return HardwareConfig(retry=RetryPolicy(link.reply_timeout_s, link.max_attempts),
                          window_timeout_s=link.window_timeout_s,
                          chids=parse_chid_map(link.chid_map))


class HardwareFingerWorld(TorchRLWorld):
    """One real finger (B = 1) for :class:`tactile_rl.agent.CuriousAgent`: a
    :class:`~tactile_rl.agent.torchrl_world.TorchRLWorld` over the spectrum-transformed
    :class:`~tactile_rl.envs.hardware.env.FingerHardwareEnv`.

    Args:
        env: the connected hardware env (the world closes it), built with
            ``positioning_key=POSITIONING_KEY``.
        config: the observation side of the world (surface, channels, spectrum); its
            simulation-only fields are not used.
        calibration_recording: the scripted recording that chooses the channels (default: recorded
            now on the simulated ``config.surface``; see
            :func:`tactile_rl.envs.finger_world.observer`).
    """

    def __init__(self, env: FingerHardwareEnv, config: FingerWorldConfig | None = None,
                 calibration_recording: Recording | None = None) -> None:
        self.finger_env = env
        self.config = config if config is not None else FingerWorldConfig()
        self.observer = observer(self.config, calibration_recording)
        super().__init__(self.observer.transformed(env, valid_key=VALID_KEY),
                         state_key="state", valid_key=VALID_KEY,
                         observation_keys=("spectrum",), step_keys=())
        self.channels = self.observer.channels
        self.num_features = self.observer.num_features
        self.windows_lost = 0
        """Steps and resets whose MEMS window was invalid (module doc)."""

    @classmethod
    def connect(cls, link: HardwareLink, encoder_calibration: EncoderCalibration,
                config: FingerWorldConfig | None = None, *, seed: int = 0) -> HardwareFingerWorld:
        """Open the serial port and bind the UDP socket of ``link``, then build the world."""
        host, port = parse_host_port(link.udp)
        env = FingerHardwareEnv.connect(link.serial, encoder_calibration, udp_host=host,
                                        udp_port=port,
                                        config=hardware_config(link), seed=seed,
                                        baudrate=link.baudrate,
                                        positioning_key=POSITIONING_KEY)
        try:
            return cls(env, config)
        except BaseException:
            env.close()
            raise

    def _counted(self, outcome: WorldStep) -> WorldStep:
        if outcome.valid is not None:
            self.windows_lost += int((~outcome.valid).sum())
        return outcome

    def reset(self, rows: np.ndarray) -> WorldStep:
        """Position the finger at random encoders; the positioning runs through the filter."""
        check_one_member(rows)
        return self._counted(super().reset(rows))

    def step(self, action: np.ndarray) -> WorldStep:
        """Run primitive ``action[0]`` (0..7) for one MEMS window."""
        check_one_member([0], action)
        return self._counted(super().step(action))

    @property
    def hardware_metrics(self) -> dict[str, int]:
        """The env's counters (:attr:`FingerHardwareEnv.hardware_metrics`) and
        ``windows_lost``."""
        return {**self.finger_env.hardware_metrics, "windows_lost": self.windows_lost}

    def disable_motors(self, error: BaseException | None = None) -> list[str]:
        """Make sure both motors got ``DI`` after ``error``; returns what failed (empty: both
        disabled). The env already sent it if ``error`` came out of its reset or step."""
        env = self.finger_env
        if error is not None and error is env.fault_error:
            return list(env.disable_failures)
        return env.controller.disable_all()

    def state_dict(self) -> dict[str, Any]:
        """The learner's side of the world (module doc); not the filter state."""
        env = self.finger_env
        return {"generator": env.generator.get_state(), "channels": list(self.channels),
                "calibration": dataclasses.asdict(env.encoder_calibration)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the start-position generator (the finger itself is repositioned at the next
        reset; see the module doc)."""
        self.observer.check_channels(state["channels"])
        env = self.finger_env
        env.generator.set_state(state["generator"])
        self._root = None  # the next call is a reset
        saved = EncoderCalibration(**state["calibration"])
        if saved != env.encoder_calibration:
            LOG.warning("the checkpoint was made with encoder calibration %s, this run uses %s:"
                        " the same RL state now means a slightly different posture", saved,
                        env.encoder_calibration)

    def close(self) -> None:
        """Disable both motors, release the port and the socket."""
        self.finger_env.close()
