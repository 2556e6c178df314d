"""The simulated tactile finger (paper section 2.2, docs/design.md#simulated-finger).

Physics (:mod:`~tactile_rl.envs.finger.model`, :mod:`~tactile_rl.envs.finger.physics`) and the
MEMS signal model (:mod:`~tactile_rl.envs.finger.skin`, :mod:`~tactile_rl.envs.finger.sensor`,
:mod:`~tactile_rl.envs.finger.surfaces`) are kept apart: the sensor model only reads the
physics' contact traces. :class:`~tactile_rl.envs.finger.simulation.FingerSimulation` is the
plain-Python finger, :class:`~tactile_rl.envs.finger.env.SimulatedFingerEnv` its TorchRL
``EnvBase``, and :mod:`~tactile_rl.envs.finger.scripted` records the paper's scripted free, tap
and slide movements.

Its names are imported when first used (:mod:`tactile_rl.lazy`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from tactile_rl.lazy import lazy_imports

if TYPE_CHECKING:
    from tactile_rl.envs.finger.faults import FaultConfig
    from tactile_rl.envs.finger.simulation import (
        PRIMITIVE_NAMES,
        PRIMITIVES,
        FingerConfig,
        FingerSimulation,
    )
    from tactile_rl.envs.finger.surfaces import SURFACES, Surface, get_surface

__getattr__, __dir__ = lazy_imports(__name__, __file__)

__all__ = ["PRIMITIVES", "PRIMITIVE_NAMES", "SURFACES", "FaultConfig", "FingerConfig",
           "FingerSimulation", "Surface", "get_surface"]
