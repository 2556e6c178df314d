"""The simulated finger as plain Python: physics + sensor + encoders + primitives + faults.

:class:`FingerSimulation` is what :class:`~tactile_rl.envs.finger.env.SimulatedFingerEnv` wraps, and
the fast path a trainer may call per step without TorchRL's ~370 us per ``step``
(docs/design.md#torchrl-cost); both give the same trajectories for the same seed (tested).

- Encoders, normalised to [0, 1]: MCP = the joint angle over its range; PDIP = how far the
  tendon is pulled in, over its span from full extension (0) to full flexion (1).
- The RL state: each encoder cut into 6 bins, ``state = 6 * bin(MCP) + bin(PDIP)`` (0..35).
- Primitives (docs/design.md#finger-primitives): MCP in {flex, extend, hold} x PDIP in
  {pull, release, hold} minus (hold, hold); a primitive ramps the MCP servo target by
  +-``mcp_step_rad`` and the tendon tension by +-``tension_step_n`` over one MEMS window
  (125 samples at 380 Hz = 0.329 s).
  Before it, the MCP target is clipped to the actual angle +-``anti_windup_rad``.
- Reset: a positioning phase drives the finger to uniformly drawn encoder positions (MCP
  0.1-0.9, PDIP 0.1-0.5): a ramp of the MCP target and of the tension that the free finger's
  compliance predicts, then two tension corrections on the measured PDIP encoder.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import torch
from numpy.typing import NDArray

from tactile_rl.envs.finger.faults import FaultConfig
from tactile_rl.envs.finger.model import MM, FingerGeometry
from tactile_rl.envs.finger.physics import FingerPhysics, PhysicsTrace, concat_traces
from tactile_rl.envs.finger.primitive_ramps import check_primitive_ramps
from tactile_rl.envs.finger.sensor import MemsImperfections, MemsResponse, MemsSensor
from tactile_rl.envs.finger.skin import MemsArrayGeometry
from tactile_rl.envs.finger.surfaces import get_surface

FloatArray = NDArray[np.float64]
WINDOW_SAMPLES = 125
"""MEMS samples per primitive (docs/design.md#signal-pipeline: round(0.33 s * 380 Hz))."""
STEPS_PER_SAMPLE = 3
"""Physics steps per MEMS sample (the physics runs at 1140 Hz)."""
PRIMITIVES: tuple[tuple[int, int], ...] = (
    (1, 1), (1, -1), (1, 0), (-1, 1), (-1, -1), (-1, 0), (0, 1), (0, -1))
"""(MCP direction, PDIP direction) of each primitive: +1 flex / pull, -1 extend / release."""
PRIMITIVE_NAMES: tuple[str, ...] = (
    "flex+pull", "flex+release", "flex", "extend+pull", "extend+release", "extend",
    "pull", "release")


def _default_start() -> tuple[float, float]:
    return (0.1, 0.9)


def _default_pdip_start() -> tuple[float, float]:
    return (0.1, 0.5)


@dataclass(frozen=True)
class FingerConfig:
    """Everything that defines a simulated finger run (docs/design.md#simulated-finger)."""

    surface: str = "grating320"
    """Surface under the finger: grating320, grating480, paper, fine_textile, coarse_textile."""
    mcp_step_rad: float = 0.3
    """How far a primitive ramps the MCP servo target."""
    tension_step_n: float = 5.0
    """How far a primitive ramps the tendon tension (kept in 0..12 N)."""
    anti_windup_rad: float = 0.03
    """Before each primitive the MCP target is clipped to the actual angle +- this."""
    mcp_start: tuple[float, float] = field(default_factory=_default_start)
    """Range of the normalised MCP encoder drawn at reset."""
    pdip_start: tuple[float, float] = field(default_factory=_default_pdip_start)
    """Range of the normalised PDIP encoder drawn at reset."""
    n_bins: int = 6
    """Bins per encoder in the RL state (6 x 6 = 36 states)."""
    faults: FaultConfig = field(default_factory=FaultConfig)
    """Injected faults (none by default)."""
    geometry: FingerGeometry = field(default_factory=FingerGeometry)
    """The finger's geometry and drives."""
    mems_geometry: MemsArrayGeometry = field(default_factory=MemsArrayGeometry)
    """The MEMS array and skin."""
    response: MemsResponse = field(default_factory=MemsResponse)
    """The MEMS sensitivities."""
    imperfections: MemsImperfections = field(default_factory=MemsImperfections)
    """The MEMS device's defects."""

    def __post_init__(self) -> None:
        get_surface(self.surface)  # a clear error for an unknown name
        for name in ("mcp_start", "pdip_start"):
            low, high = getattr(self, name)
            if not 0.0 <= low <= high <= 1.0:
                raise ValueError(f"{name} must satisfy 0 <= low <= high <= 1, got {(low, high)}")
        if self.n_bins < 1:
            raise ValueError(f"n_bins must be >= 1, got {self.n_bins}")
        check_primitive_ramps(self.mcp_step_rad, self.tension_step_n, self.anti_windup_rad)

    @property
    def n_states(self) -> int:
        return self.n_bins * self.n_bins


class FingerSimulation:
    """The finger, its MEMS array and one surface, stepped one primitive at a time.

    Args:
        config: the run's configuration.
        seed: seed of the start positions, fault draws and sensor noise.
    """

    def __init__(self, config: FingerConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else FingerConfig()
        surface = get_surface(self.config.surface)
        self.surface = surface
        self.physics = FingerPhysics(self.config.geometry, surface.friction)
        self.sensor = MemsSensor(surface, self.config.mems_geometry, self.config.response,
                                 self.config.imperfections)
        self.sensor.dead_channels = self.config.faults.dead_channels
        self.generator = torch.Generator()
        g = self.config.geometry
        self._mcp_range = g.mcp_range_rad
        self._tendon_flexed_m, self._tendon_open_m = g.tendon_range_m
        # Free-finger compliance of the tendon (m/N): how far 1 N pulls it in at equilibrium.
        self._compliance_m_per_n = ((g.pip_moment_arm_mm * MM) ** 2 / g.pip_stiffness_nm_per_rad
                                    + (g.dip_moment_arm_mm * MM) ** 2
                                    / g.dip_stiffness_nm_per_rad)
        self._fault_active = False
        self._stuck: FloatArray = np.zeros(2)
        self.last_trace: PhysicsTrace | None = None
        self.last_positioning: FloatArray | None = None
        """[16, 250] the whole MEMS record of the last reset's positioning (two windows)."""
        self.seed(seed)

    # ---- seeding and state -----------------------------------------------------------------
    def seed(self, seed: int) -> None:
        """Re-seed the draws and the sensor's noise; put the finger back in its home pose."""
        self.generator.manual_seed(int(seed))
        sensor_seed = int(torch.randint(2**62, (), generator=self.generator))
        self.sensor.reset_stream(sensor_seed)
        lo = self._mcp_range[0]
        self.physics.reset_pose((lo, 0.0, 0.0))

    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue bit-exactly: RNGs, physics, sensor stream, faults."""
        data = self.physics.data
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        full = np.zeros(mujoco.mj_stateSize(self.physics.model, spec))
        mujoco.mj_getState(self.physics.model, data, full, spec)
        return {"generator": self.generator.get_state(), "physics": full,
                "warmstart": data.qacc_warmstart.copy(),
                "commands": (self.physics.mcp_target_rad, self.physics.tension_n),
                "sensor": self.sensor.get_state(), "fault_active": self._fault_active,
                "stuck": self._stuck.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.generator.set_state(state["generator"])
        model, data = self.physics.model, self.physics.data
        mujoco.mj_setState(model, data, np.asarray(state["physics"]),
                           mujoco.mjtState.mjSTATE_FULLPHYSICS)
        data.qacc_warmstart[:] = state["warmstart"]
        self.physics.mcp_target_rad, self.physics.tension_n = state["commands"]
        data.ctrl[:] = state["commands"]
        mujoco.mj_forward(model, data)
        self.sensor.set_state(state["sensor"])
        self._fault_active = bool(state["fault_active"])
        self._stuck = np.asarray(state["stuck"], dtype=np.float64)

    # ---- encoders --------------------------------------------------------------------------
    def true_encoders(self) -> FloatArray:
        """[2] the normalised MCP and PDIP encoders, as the motors measure them."""
        lo, hi = self._mcp_range
        mcp = (self.physics.mcp_angle() - lo) / (hi - lo)
        span = self._tendon_open_m - self._tendon_flexed_m
        pdip = (self._tendon_open_m - self.physics.tendon_length()) / span
        return np.clip(np.array([mcp, pdip]), 0.0, 1.0)

    def _read_encoders(self) -> FloatArray:
        reading = self.true_encoders()
        faults = self.config.faults
        if self._fault_active:
            i = 0 if faults.encoder == "mcp" else 1
            if faults.encoder_mode == "stuck":
                reading[i] = self._stuck[i]
            elif float(torch.rand((), generator=self.generator)) < faults.jump_probability:
                reading[i] = float(torch.rand((), generator=self.generator))
        return reading

    def state_of(self, encoders: FloatArray) -> int:
        """The RL state (0..35) of normalised encoder readings."""
        n = self.config.n_bins
        bins = np.minimum((np.asarray(encoders) * n).astype(np.int64), n - 1)
        return int(bins[0] * n + bins[1])

    # ---- positioning and primitives --------------------------------------------------------
    def _run(self, mcp_target_rad: float, tension_n: float, samples: int) -> FloatArray:
        trace = self.physics.ramp(mcp_target_rad, tension_n, samples * STEPS_PER_SAMPLE)
        self.last_trace = trace
        return self.sensor.window(trace)

    def run_segments(self, segments: list[tuple[float, float, int]]) -> FloatArray:
        """Ramp through ``(mcp_target_rad, tension_n, physics_steps)`` segments in turn, one
        continuous MEMS record [16, total_steps / 3] (a scripted movement's window)."""
        traces = [self.physics.ramp(target, tension, steps) for target, tension, steps in segments]
        trace = concat_traces(traces)
        self.last_trace = trace
        return self.sensor.window(trace)

    def anti_windup(self) -> float:
        """Clip the MCP target to the actual angle +- anti_windup_rad; returns the target."""
        angle = self.physics.mcp_angle()
        width = self.config.anti_windup_rad
        self.physics.mcp_target_rad = float(np.clip(self.physics.mcp_target_rad,
                                                    angle - width, angle + width))
        return self.physics.mcp_target_rad

    def position(self, mcp_encoder: float, pdip_encoder: float) -> FloatArray:
        """Drive the finger to the given normalised encoders; returns its MEMS record [16, 250]
        (two windows)."""
        lo, hi = self._mcp_range
        target = lo + mcp_encoder * (hi - lo)
        span = self._tendon_open_m - self._tendon_flexed_m
        tension = pdip_encoder * span / self._compliance_m_per_n
        windows = [self._run(target, tension, 125)]
        for samples in (63, 62):
            error = pdip_encoder - self.true_encoders()[1]
            tension = tension + error * span / self._compliance_m_per_n
            windows.append(self._run(target, tension, samples))
        return np.concatenate(windows, axis=1)

    def reset(self) -> tuple[FloatArray, int, FloatArray]:
        """Start an episode: draw start encoders and faults, position the finger.

        Returns:
            ``(encoders [2], state, mems [16, 125])``; mems is the positioning's last window.
        """
        c = self.config
        draws = torch.rand(3, generator=self.generator, dtype=torch.float64).numpy()
        mcp = c.mcp_start[0] + draws[0] * (c.mcp_start[1] - c.mcp_start[0])
        pdip = c.pdip_start[0] + draws[1] * (c.pdip_start[1] - c.pdip_start[0])
        self._fault_active = (c.faults.encoder != "none"
                              and draws[2] < c.faults.episode_probability)
        self.last_positioning = self.position(float(mcp), float(pdip))
        mems = self.last_positioning[:, -WINDOW_SAMPLES:]
        self._stuck = self.true_encoders()
        encoders = self._read_encoders()
        return encoders, self.state_of(encoders), mems

    def step(self, action: int) -> tuple[FloatArray, int, FloatArray]:
        """Run primitive ``action`` (0..7) for one window.

        Returns:
            ``(encoders [2], state, mems [16, 125])``.
        """
        if not 0 <= int(action) < len(PRIMITIVES):
            raise ValueError(f"action must be in [0, {len(PRIMITIVES)}), got {action!r}")
        mcp_dir, pdip_dir = PRIMITIVES[int(action)]
        c = self.config
        start = self.anti_windup()
        mems = self._run(start + mcp_dir * c.mcp_step_rad,
                         self.physics.tension_n + pdip_dir * c.tension_step_n, WINDOW_SAMPLES)
        encoders = self._read_encoders()
        return encoders, self.state_of(encoders), mems
