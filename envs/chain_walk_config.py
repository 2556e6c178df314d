"""The chain walk's configuration (section 3.1.1), in a module of the standard library alone:
the command line builds its options from it without importing torch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tactile_rl.config import check_unit_interval


def _paper_goal() -> tuple[int, ...]:
    return tuple(range(15, 20))


@dataclass(frozen=True)
class ChainWalkConfig:
    """The chain walk's parameters (section 3.1.1)."""

    n_states: int = 20
    """Number of states n (the paper: 20)."""
    p_reverse: float = 0.1
    """Probability that a primitive has the reverse effect."""
    p_stay: float = 0.1
    """Probability that a primitive has no effect."""
    p_sensor_noise: float = 0.1
    """Probability that the sensor reads a uniformly drawn state instead of the true one."""
    start_state: int = 0
    """State at reset (0-based; the paper's state 1)."""
    goal_states: tuple[int, ...] = field(default_factory=_paper_goal)
    """States whose arrival pays the external reward 1 (0-based; the paper's 16..20)."""

    def __post_init__(self) -> None:
        if int(self.n_states) != self.n_states or self.n_states < 2:
            raise ValueError(f"n_states must be an integer >= 2, got {self.n_states!r}")
        check_unit_interval("p_reverse", self.p_reverse)
        check_unit_interval("p_stay", self.p_stay)
        check_unit_interval("p_sensor_noise", self.p_sensor_noise)
        if self.p_reverse + self.p_stay > 1.0:
            raise ValueError(
                f"p_reverse + p_stay must be <= 1, got {self.p_reverse} + {self.p_stay}")
        if not 0 <= self.start_state < self.n_states:
            raise ValueError(
                f"start_state must be in [0, {self.n_states}), got {self.start_state!r}")
        object.__setattr__(self, "goal_states", tuple(int(g) for g in self.goal_states))
        bad = [g for g in self.goal_states if not 0 <= g < self.n_states]
        if bad:
            raise ValueError(f"goal_states must lie in [0, {self.n_states}), got {bad}")
