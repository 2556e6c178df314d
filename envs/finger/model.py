"""The finger's MuJoCo model (paper section 2.2.1, docs/design.md#finger-feasibility), built from a
geometry dataclass.

The finger lies in the world's x-z plane: the MCP sits ``mcp_height_mm`` above the surface
top (z = 0), the extended finger points along +x, and every hinge turns about +y so that a
positive angle flexes (the fingertip moves down, towards the surface). The joints are:

- ``mcp``: driven by a position servo (``mcp_servo``, kp N m/rad, torque-limited), the
  lead-screw motor of the real finger;
- ``pip`` and ``dip``: coupled by the fixed tendon ``pdip`` (length = -r_pip q_pip -
  r_dip q_dip, so pulling shortens it and flexes both) pulled by the tension motor
  ``pdip_motor`` (ctrl = tension in N) and extended by joint springs.

Only the two motor encoders are observable (the MCP angle and the tendon length); the
joint-angle sensors defined here are for drawings and tests, never for the agent. The
``pad`` (an ellipsoid on the palmar side of the distal phalanx, softer than the rest) carries
the 2x2 MEMS array at the site ``mems``; the contact sensors report the net force between the
pad (or the rest of the finger) and the ``surface`` block, so the sensor model sees contact
without per-step Python work.
"""

from __future__ import annotations

from dataclasses import dataclass

MM = 1e-3
"""Metres per millimetre."""


@dataclass(frozen=True)
class FingerGeometry:
    """Geometry, joints, drives and contact of the simulated finger (human-sized)."""

    proximal_mm: float = 45.0
    """Length of the proximal phalanx (MCP to PIP)."""
    middle_mm: float = 26.0
    """Length of the middle phalanx (PIP to DIP)."""
    distal_mm: float = 18.0
    """Length of the distal phalanx (DIP to tip)."""
    radii_mm: tuple[float, float, float] = (7.0, 6.0, 5.0)
    """Capsule radii of the proximal, middle and distal phalanges."""
    pad_centre_mm: float = 11.0
    """Distance of the pad's centre from the DIP along the phalanx."""
    mems_along_mm: float = 15.5
    """Distance of the MEMS array's centre from the DIP; it sits on the pad's palmar skin,
    towards the tip, where pad contact happens with the phalanx tilted (~30 degrees)."""
    pad_half_axes_mm: tuple[float, float, float] = (7.0, 5.0, 3.0)
    """Half-axes of the ellipsoidal pad (along the phalanx, across, palmar depth)."""
    pad_offset_mm: float = 3.0
    """Palmar offset of the pad's centre from the distal phalanx's axis."""
    mcp_height_mm: float = 40.0
    """Height of the MCP axis above the surface top."""
    mcp_range_rad: tuple[float, float] = (-0.4, 0.8)
    """MCP joint range; also the range the MCP encoder is normalised over."""
    pip_range_rad: tuple[float, float] = (0.0, 1.6)
    """PIP range (the stop at 0 lets contact flatten the pad, docs/design.md#finger-feasibility)."""
    dip_range_rad: tuple[float, float] = (-0.3, 1.3)
    """DIP range (hyperextension to -0.3 rad under contact)."""
    pip_moment_arm_mm: float = 6.0
    """Tendon moment arm at the PIP."""
    dip_moment_arm_mm: float = 2.0
    """Tendon moment arm at the DIP (3:1 with the PIP; 6:4 curls the distal,
    docs/design.md#finger-feasibility)."""
    pip_stiffness_nm_per_rad: float = 0.045
    """Torsional extension spring of the PIP."""
    dip_stiffness_nm_per_rad: float = 0.02
    """Torsional extension spring of the DIP."""
    pdip_damping_nms_per_rad: float = 0.0008
    """Viscous damping of the PIP and DIP."""
    mcp_kp_nm_per_rad: float = 10.0
    """MCP position-servo stiffness."""
    mcp_kv_nms_per_rad: float = 0.05
    """MCP position-servo damping."""
    mcp_torque_limit_nm: float = 0.3
    """MCP motor torque limit."""
    tension_max_n: float = 12.0
    """Largest tendon tension the PDIP motor applies."""
    pad_solref: tuple[float, float] = (0.012, 1.0)
    """Contact time constant (s) and damping ratio of the soft pad."""
    body_solref: tuple[float, float] = (0.004, 1.0)
    """Contact time constant (s) and damping ratio of the rest of the finger."""
    density_kg_m3: float = 1100.0
    """Density of the phalanges."""
    timestep_s: float = 1.0 / 1140.0
    """Physics step: three steps per 380 Hz MEMS sample, 375 per 0.329 s primitive."""

    def __post_init__(self) -> None:
        for name in ("proximal_mm", "middle_mm", "distal_mm", "mcp_height_mm",
                     "pip_moment_arm_mm", "dip_moment_arm_mm", "timestep_s",
                     "mcp_kp_nm_per_rad", "mcp_torque_limit_nm", "tension_max_n"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("mcp_range_rad", "pip_range_rad", "dip_range_rad"):
            low, high = getattr(self, name)
            if not low < high:
                raise ValueError(f"{name} must be (low, high) with low < high, got {(low, high)}")

    @property
    def tendon_range_m(self) -> tuple[float, float]:
        """The tendon length at full flexion and at full extension (the PDIP encoder's span)."""
        arms = (self.pip_moment_arm_mm * MM, self.dip_moment_arm_mm * MM)
        flexed = -arms[0] * self.pip_range_rad[1] - arms[1] * self.dip_range_rad[1]
        return flexed, 0.0


def _v(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def build_mjcf(geometry: FingerGeometry) -> str:
    """The MJCF text of the finger over a surface block (the surface friction is set later).

    Args:
        geometry: lengths, joints, drives and contact parameters.

    Returns:
        An MJCF string for ``mujoco.MjModel.from_xml_string``.
    """
    g = geometry
    r1, r2, r3 = (r * MM for r in g.radii_mm)
    l1, l2, l3 = g.proximal_mm * MM, g.middle_mm * MM, g.distal_mm * MM
    pad = tuple(a * MM for a in g.pad_half_axes_mm)
    pad_x, pad_z = g.pad_centre_mm * MM, -g.pad_offset_mm * MM
    du = (g.mems_along_mm - g.pad_centre_mm) / g.pad_half_axes_mm[0]
    if not abs(du) < 1:
        raise ValueError("mems_along_mm must lie within the pad's length")
    mems_x = g.mems_along_mm * MM
    mems_z = pad_z - pad[2] * (1.0 - du**2) ** 0.5  # on the pad's palmar skin
    spring = 'springref="0"'
    return f"""<mujoco model="tactile_finger">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{g.timestep_s:.9g}" cone="elliptic" impratio="1" integrator="implicitfast"/>
  <default>
    <geom density="{g.density_kg_m3:g}" solref="{_v(*g.body_solref)}" condim="3"
          friction="0.3 0.005 0.0001"/>
    <joint solreflimit="0.003 1"/>
  </default>
  <worldbody>
    <geom name="surface" type="box" size="0.07 0.02 0.01" pos="0.06 0 -0.01"
          rgba="0.6 0.5 0.4 1"/>
    <body name="proximal" pos="0 0 {g.mcp_height_mm * MM:.6g}">
      <joint name="mcp" type="hinge" axis="0 1 0" range="{_v(*g.mcp_range_rad)}"
             armature="0.0005" damping="0.002"/>
      <geom name="proximal" type="capsule" fromto="0 0 0 {l1:.6g} 0 0" size="{r1:.6g}"/>
      <body name="middle" pos="{l1:.6g} 0 0">
        <joint name="pip" type="hinge" axis="0 1 0" range="{_v(*g.pip_range_rad)}"
               stiffness="{g.pip_stiffness_nm_per_rad:g}" {spring}
               damping="{g.pdip_damping_nms_per_rad:g}" armature="0.00002"/>
        <geom name="middle" type="capsule" fromto="0 0 0 {l2:.6g} 0 0" size="{r2:.6g}"/>
        <body name="distal" pos="{l2:.6g} 0 0">
          <joint name="dip" type="hinge" axis="0 1 0" range="{_v(*g.dip_range_rad)}"
                 stiffness="{g.dip_stiffness_nm_per_rad:g}" {spring}
                 damping="{g.pdip_damping_nms_per_rad:g}" armature="0.00001"/>
          <geom name="distal" type="capsule" fromto="0 0 0 {l3 - r3:.6g} 0 0"
                size="{r3:.6g}"/>
          <geom name="pad" type="ellipsoid" pos="{pad_x:.6g} 0 {pad_z:.6g}"
                size="{_v(*pad)}" solref="{_v(*g.pad_solref)}" rgba="0.9 0.6 0.6 1"/>
          <site name="mems" pos="{mems_x:.6g} 0 {mems_z:.6g}" size="0.001"/>
          <site name="tip" pos="{l3:.6g} 0 0" size="0.001"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="proximal" body2="middle"/>
    <exclude body1="middle" body2="distal"/>
  </contact>
  <tendon>
    <fixed name="pdip">
      <joint joint="pip" coef="{-g.pip_moment_arm_mm * MM:.6g}"/>
      <joint joint="dip" coef="{-g.dip_moment_arm_mm * MM:.6g}"/>
    </fixed>
  </tendon>
  <actuator>
    <position name="mcp_servo" joint="mcp" kp="{g.mcp_kp_nm_per_rad:g}"
              kv="{g.mcp_kv_nms_per_rad:g}"
              forcerange="{_v(-g.mcp_torque_limit_nm, g.mcp_torque_limit_nm)}"
              ctrlrange="{_v(g.mcp_range_rad[0] - 0.5, g.mcp_range_rad[1] + 0.5)}"/>
    <motor name="pdip_motor" tendon="pdip" gear="-1" ctrlrange="0 {g.tension_max_n:g}"/>
  </actuator>
  <sensor>
    <contact name="pad_contact" geom1="pad" geom2="surface" data="found force pos"
             reduce="netforce" num="1"/>
    <contact name="body_contact" body1="distal" geom2="surface" data="found force"
             reduce="netforce" num="1"/>
    <framepos name="mems_pos" objtype="site" objname="mems"/>
    <framexaxis name="mems_axis" objtype="site" objname="mems"/>
    <framelinvel name="mems_vel" objtype="site" objname="mems"/>
    <jointpos name="q_mcp" joint="mcp"/>
    <jointpos name="q_pip" joint="pip"/>
    <jointpos name="q_dip" joint="dip"/>
    <tendonpos name="pdip_length" tendon="pdip"/>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
  </sensor>
</mujoco>
"""
