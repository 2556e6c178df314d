"""Faults of the real platform, simulated on request (docs/design.md#finger-faults, paper section
3.2.2).

All are off by default. An encoder fault corrupts what the agent reads, not the motor's own
control loop; the paper saw the finger "getting stuck (caused by faulty encoder readouts)".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from tactile_rl.envs.finger.sensor import N_CHANNELS

ENCODERS = ("none", "mcp", "pdip")
ENCODER_MODES = ("stuck", "jump")


@dataclass(frozen=True)
class FaultConfig:
    """Which faults to inject, and how often."""

    encoder: Literal["none", "mcp", "pdip"] = "none"
    """The encoder that fails (``none``: no encoder fault)."""
    encoder_mode: Literal["stuck", "jump"] = "stuck"
    """``stuck``: the reading freezes at its episode-start value for the whole episode;
    ``jump``: at each step, with ``jump_probability``, it reads a uniformly random value."""
    episode_probability: float = 1.0
    """Chance that an episode has the encoder fault (drawn at every reset)."""
    jump_probability: float = 0.2
    """Per-step chance of a garbage reading in ``jump`` mode."""
    dead_channels: tuple[int, ...] = ()
    """MEMS channels (0..15) that are dead: they read their constant offset."""

    def __post_init__(self) -> None:
        if self.encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {', '.join(ENCODERS)}; "
                             f"got {self.encoder!r}")
        if self.encoder_mode not in ENCODER_MODES:
            raise ValueError(f"encoder_mode must be one of {', '.join(ENCODER_MODES)}; "
                             f"got {self.encoder_mode!r}")
        for name in ("episode_probability", "jump_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value!r}")
        object.__setattr__(self, "dead_channels", tuple(int(c) for c in self.dead_channels))
        bad = [c for c in self.dead_channels if not 0 <= c < N_CHANNELS]
        if bad:
            raise ValueError(f"dead_channels must lie in [0, {N_CHANNELS}), got {bad}")
