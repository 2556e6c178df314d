"""The real finger (docs/design.md#hardware): transports under codecs under an env, and an emulator.

- :mod:`~tactile_rl.envs.hardware.transport`: bytes over a serial port or a UDP socket;
- :mod:`~tactile_rl.envs.hardware.motion` (:class:`SerialMotionController`) and
  :mod:`~tactile_rl.envs.hardware.mems_udp` (:class:`MemsUdpReceiver`): the two wire protocols;
- :mod:`~tactile_rl.envs.hardware.env` (:class:`FingerHardwareEnv`): the TorchRL env, with the
  keys and specs of the simulated finger; :mod:`~tactile_rl.envs.hardware.calibration`: encoder
  calibration;
- :mod:`~tactile_rl.envs.hardware.emulator` (:class:`FingerEmulator`) and
  :mod:`~tactile_rl.envs.hardware.faults`: the simulated finger behind both protocols, with
  fault injection.

Its names are imported when first used (:mod:`tactile_rl.lazy`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from tactile_rl.lazy import lazy_imports

if TYPE_CHECKING:
    from tactile_rl.envs.hardware.calibration import EncoderCalibration, calibrate_encoders
    from tactile_rl.envs.hardware.env import FingerHardwareEnv, HardwareConfig
    from tactile_rl.envs.hardware.mems_udp import MemsUdpReceiver, WindowPolicy
    from tactile_rl.envs.hardware.motion import RetryPolicy, SerialMotionController

__getattr__, __dir__ = lazy_imports(__name__, __file__)

__all__ = ["EncoderCalibration", "FingerHardwareEnv", "HardwareConfig", "MemsUdpReceiver",
           "RetryPolicy", "SerialMotionController", "WindowPolicy", "calibrate_encoders"]
