"""The rule on the finger's primitive ramps, in the standard library alone: the simulation's
configuration (:class:`tactile_rl.envs.finger.simulation.FingerConfig`) and the world's
(:class:`tactile_rl.envs.finger_world_config.FingerWorldConfig`, which the command line reads
without importing the simulation) both check their ramps with it."""

from __future__ import annotations


def check_primitive_ramps(mcp_step_rad: float, tension_step_n: float,
                          anti_windup_rad: float) -> None:
    """Refuse a negative MCP ramp, tension ramp or anti-windup margin."""
    if mcp_step_rad < 0 or tension_step_n < 0 or anti_windup_rad < 0:
        raise ValueError("mcp_step_rad, tension_step_n and anti_windup_rad must be >= 0")
