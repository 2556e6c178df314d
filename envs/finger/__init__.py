"""The simulated tactile finger (paper section 2.2, DESIGN 2.8).

Physics (:mod:`~envs.finger.model`, :mod:`~envs.finger.physics`) and the MEMS signal model
(:mod:`~envs.finger.skin`, :mod:`~envs.finger.sensor`, :mod:`~envs.finger.surfaces`) are
kept apart: the sensor model only reads the physics' contact traces.
:class:`~envs.finger.simulation.FingerSimulation` is the plain-Python finger,
:class:`~envs.finger.env.SimulatedFingerEnv` its TorchRL ``EnvBase``, and
:mod:`~envs.finger.scripted` records the paper's scripted free, tap and slide movements.
"""

from __future__ import annotations

from envs.finger.faults import FaultConfig
from envs.finger.simulation import PRIMITIVE_NAMES, PRIMITIVES, FingerConfig, FingerSimulation
from envs.finger.surfaces import SURFACES, Surface, get_surface

__all__ = ["PRIMITIVES", "PRIMITIVE_NAMES", "SURFACES", "FaultConfig", "FingerConfig",
           "FingerSimulation", "Surface", "get_surface"]
