"""What the agent needs of an environment in its inner loop: a plain, unbatched step.

The trainers adapt each TorchRL env to this (the env's own plain-torch step function, tested to
give the same trajectories as its ``EnvBase``), since a TorchRL ``step`` call costs more than
the whole decision (DESIGN 4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from torch import Tensor


@dataclass
class Observation:
    """One step's outcome.

    Attributes:
        state: the RL state s' (an index into the model).
        sensor: the abstractor's input for this step.
        truth: what the abstractor's ``update`` learns from (the chain walk's true state;
            the sensor itself elsewhere).
        external_reward: the task's reward for this step (0 in curious mode).
        valid: False when the step's sensor reading was lost (the real finger's MEMS window
            had too much missing data): the step happened and ``state`` is real, but
            ``sensor`` and ``truth`` must not be used (no cluster, no abstractor update, no
            primitive sample in the model).
    """

    state: int
    sensor: Tensor
    truth: Tensor
    external_reward: float = 0.0
    valid: bool = True


class World(Protocol):
    """A single environment as the agent's inner loop sees it."""

    n_states: int
    n_primitives: int

    def reset(self) -> Observation:
        """Start an episode (or restart after the top module ended)."""

    def step(self, action: int) -> Observation:
        """Apply primitive ``action``."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-exactly (RNG states)."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        ...
