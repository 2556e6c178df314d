"""MuJoCo physics of the finger: open-loop ramps of the two motor commands, run in C.

A primitive is a linear ramp of the MCP servo target (rad) and the tendon tension (N). The
whole ramp is one ``mujoco.rollout.rollout`` call: MuJoCo steps it in C and records the
model's sensors (contact force and position, MEMS site pose and velocity, joint angles) at
every physics step, so there is no Python work inside the physics loop (docs/design.md#mujoco-speed:
per-step Python probing cut the real-time factor from 74x to 22x).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np
from numpy.typing import NDArray

from tactile_rl.envs.finger.model import FingerGeometry, build_mjcf

FloatArray = NDArray[np.float64]
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True)
class PhysicsTrace:
    """What the model's sensors recorded at every physics step of one ramp (world frame, SI).

    Shapes: ``[n]`` or ``[n, 3]`` for n physics steps.
    """

    pad_force_n: FloatArray
    """[n, 3] net force between the pad and the surface; -z component = normal load."""
    pad_pos_m: FloatArray
    """[n, 3] force-weighted contact point of the pad on the surface (0 when no contact)."""
    distal_force_n: FloatArray
    """[n, 3] net force between the whole distal phalanx (pad, tip, nail) and the surface."""
    mems_pos_m: FloatArray
    """[n, 3] position of the MEMS array's centre."""
    mems_axis: FloatArray
    """[n, 3] the distal phalanx's long axis (unit vector): the array's x direction."""
    mems_vel_m_s: FloatArray
    """[n, 3] velocity of the MEMS array's centre."""
    joints_rad: FloatArray
    """[n, 3] MCP, PIP and DIP angles (hidden from the agent)."""
    tendon_m: FloatArray
    """[n] PDIP tendon length (the PDIP encoder)."""
    tip_pos_m: FloatArray
    """[n, 3] the fingertip's position (for drawings)."""

    @property
    def pad_normal_n(self) -> FloatArray:
        """[n] normal load of the pad on the surface (>= 0)."""
        return np.maximum(-self.pad_force_n[:, 2], 0.0)

    @property
    def distal_normal_n(self) -> FloatArray:
        """[n] normal load of the whole distal phalanx on the surface (>= 0)."""
        return np.maximum(-self.distal_force_n[:, 2], 0.0)


class FingerPhysics:
    """The finger's MuJoCo model and data, stepped one ramp at a time.

    Args:
        geometry: the finger's geometry and drives.
        friction: sliding friction coefficient between the finger and the surface.
    """

    def __init__(self, geometry: FingerGeometry | None = None, friction: float = 0.3) -> None:
        self.geometry = geometry if geometry is not None else FingerGeometry()
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.geometry))
        self.data = mujoco.MjData(self.model)
        self._surface_geom = self.model.geom("surface").id
        self.set_friction(friction)
        slices = {}
        for i in range(self.model.nsensor):
            sensor = self.model.sensor(i)
            slices[sensor.name] = slice(int(sensor.adr[0]), int(sensor.adr[0] + sensor.dim[0]))
        self._slices = slices
        self._state = np.zeros(mujoco.mj_stateSize(self.model, _STATE))
        self.mcp_target_rad = 0.0
        self.tension_n = 0.0
        self.reset_pose((0.0, 0.0, 0.0))

    @property
    def dt_s(self) -> float:
        """The physics step."""
        return float(self.model.opt.timestep)

    def set_friction(self, friction: float) -> None:
        """Set the sliding friction of the surface (MuJoCo takes the max over a geom pair, so
        the finger's geoms carry a lower value)."""
        if not 0.0 < friction <= 2.0:
            raise ValueError(f"friction must be in (0, 2], got {friction!r}")
        self.model.geom_friction[:, 0] = min(0.05, friction)
        self.model.geom_friction[self._surface_geom, 0] = friction

    def reset_pose(self, joints_rad: tuple[float, float, float], *, mcp_target_rad: float | None
                   = None, tension_n: float = 0.0) -> None:
        """Put the finger at rest in the given MCP/PIP/DIP angles and set the motor commands."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:3] = joints_rad
        self.mcp_target_rad = joints_rad[0] if mcp_target_rad is None else mcp_target_rad
        self.tension_n = tension_n
        self.data.ctrl[:] = (self.mcp_target_rad, tension_n)
        mujoco.mj_forward(self.model, self.data)

    def joints(self) -> FloatArray:
        """[3] the current MCP, PIP and DIP angles (hidden from the agent)."""
        return np.array(self.data.qpos[:3], dtype=np.float64)

    def mcp_angle(self) -> float:
        """The MCP motor encoder (rad): the lead screws make it the joint's angle."""
        return float(self.data.qpos[0])

    def tendon_length(self) -> float:
        """The PDIP motor encoder: the tendon's length (m)."""
        return float(self.data.ten_length[0])

    def ramp(self, mcp_target_rad: float, tension_n: float, n_steps: int) -> PhysicsTrace:
        """Ramp both commands linearly from their current values to the given ones.

        Args:
            mcp_target_rad: the MCP servo target at the end of the ramp.
            tension_n: the tendon tension at the end of the ramp (clipped to [0, max]).
            n_steps: physics steps of the ramp.

        Returns:
            The sensors' record of every step.
        """
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        tension_n = float(np.clip(tension_n, 0.0, self.geometry.tension_max_n))
        frac = np.arange(1, n_steps + 1, dtype=np.float64) / n_steps
        control = np.empty((1, n_steps, 2))
        control[0, :, 0] = self.mcp_target_rad + frac * (mcp_target_rad - self.mcp_target_rad)
        control[0, :, 1] = self.tension_n + frac * (tension_n - self.tension_n)
        mujoco.mj_getState(self.model, self.data, self._state, _STATE)
        states, sensors = mujoco.rollout.rollout(
            self.model, self.data, self._state[None], control,
            initial_warmstart=self.data.qacc_warmstart[None].copy())
        mujoco.mj_setState(self.model, self.data, states[0, -1], _STATE)
        self.data.ctrl[:] = control[0, -1]
        mujoco.mj_forward(self.model, self.data)
        self.mcp_target_rad, self.tension_n = float(mcp_target_rad), tension_n
        return self._trace(sensors[0])

    def _trace(self, sensors: FloatArray) -> PhysicsTrace:
        s = self._slices
        pad_found = sensors[:, s["pad_contact"]][:, 0]
        pad_pos = sensors[:, s["pad_contact"]][:, 4:7] * (pad_found[:, None] > 0)
        joints = np.stack([sensors[:, s[n]][:, 0] for n in ("q_mcp", "q_pip", "q_dip")], axis=1)
        return PhysicsTrace(
            pad_force_n=sensors[:, s["pad_contact"]][:, 1:4].copy(),
            pad_pos_m=pad_pos,
            distal_force_n=sensors[:, s["body_contact"]][:, 1:4].copy(),
            mems_pos_m=sensors[:, s["mems_pos"]].copy(),
            mems_axis=sensors[:, s["mems_axis"]].copy(),
            mems_vel_m_s=sensors[:, s["mems_vel"]].copy(),
            joints_rad=joints,
            tendon_m=sensors[:, s["pdip_length"]][:, 0].copy(),
            tip_pos_m=sensors[:, s["tip_pos"]].copy(),
        )


def concat_traces(traces: list[PhysicsTrace]) -> PhysicsTrace:
    """Join consecutive ramps' traces into one."""
    if not traces:
        raise ValueError("concat_traces needs at least one trace")
    names = PhysicsTrace.__dataclass_fields__
    return PhysicsTrace(**{n: np.concatenate([getattr(t, n) for t in traces]) for n in names})
