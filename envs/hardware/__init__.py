"""The real finger (DESIGN 2.9): transports under codecs under an env, and an emulator.

- :mod:`~envs.hardware.transport`: bytes over a serial port or a UDP socket;
- :mod:`~envs.hardware.motion` (:class:`SerialMotionController`) and
  :mod:`~envs.hardware.mems_udp` (:class:`MemsUdpReceiver`): the two wire protocols;
- :mod:`~envs.hardware.env` (:class:`FingerHardwareEnv`): the TorchRL env, with the keys and
  specs of the simulated finger; :mod:`~envs.hardware.calibration`: encoder calibration;
- :mod:`~envs.hardware.emulator` (:class:`FingerEmulator`) and :mod:`~envs.hardware.faults`:
  the simulated finger behind both protocols, with fault injection.
"""

from __future__ import annotations

from envs.hardware.calibration import EncoderCalibration, calibrate
from envs.hardware.env import FingerHardwareEnv, HardwareConfig
from envs.hardware.mems_udp import MemsUdpReceiver, WindowPolicy
from envs.hardware.motion import RetryPolicy, SerialMotionController

__all__ = ["EncoderCalibration", "FingerHardwareEnv", "HardwareConfig", "MemsUdpReceiver",
           "RetryPolicy", "SerialMotionController", "WindowPolicy", "calibrate"]
