"""Independent random streams for a batch of agents (or worlds), one per member.

Each member draws uniforms in [0, 1) from its own ``numpy`` generator, served from a block
that is refilled when used up, so a member's sequence does not depend on how many others
there are or on how many draws they make: the batched engine gives every agent the
decisions it would make alone with the same seed (tested against the single-agent engine
through :class:`StreamView`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

BLOCK = 1024
"""Uniforms drawn per refill of one member's block."""


class UniformStreams:
    """One stream of uniforms per member, seeded by ``seeds``."""

    def __init__(self, seeds: Sequence[int], block: int = BLOCK) -> None:
        if len(seeds) == 0:
            raise ValueError("UniformStreams needs at least one seed")
        if block < 1:
            raise ValueError(f"block must be >= 1, got {block}")
        self.generators = [np.random.default_rng(int(seed)) for seed in seeds]
        self.block = block
        self.buffer = np.zeros((len(seeds), block))
        self.position = np.full(len(seeds), block)  # every block starts used up

    def __len__(self) -> int:
        return len(self.generators)

    def take(self, rows: np.ndarray) -> np.ndarray:
        """The next uniform of each member in ``rows`` (distinct indices), ``[len(rows)]``."""
        used_up = rows[self.position[rows] >= self.block]
        for row in used_up:
            self.buffer[row] = self.generators[row].random(self.block)
            self.position[row] = 0
        values = self.buffer[rows, self.position[rows]]
        self.position[rows] += 1
        return values

    def state_dict(self) -> dict[str, Any]:
        return {"generators": [g.bit_generator.state for g in self.generators],
                "buffer": self.buffer.copy(), "position": self.position.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if len(state["generators"]) != len(self.generators):
            raise ValueError(f"the saved streams have {len(state['generators'])} members, "
                             f"these {len(self.generators)}")
        for generator, saved in zip(self.generators, state["generators"], strict=True):
            generator.bit_generator.state = saved
        self.buffer[...] = state["buffer"]
        self.position[...] = state["position"]


def pick(u: np.ndarray, n: np.ndarray) -> np.ndarray:
    """A uniform draw from ``range(n)`` for each ``u`` in [0, 1): ``floor(u n)``."""
    return np.minimum((u * n).astype(np.int64), n - 1)


class StreamView:
    """Member ``row`` of :class:`UniformStreams` with the two calls the single-agent engine
    makes of its generator (``random()`` and ``integers(n)``), drawing as the batched engine
    does."""

    def __init__(self, streams: UniformStreams, row: int) -> None:
        self.streams = streams
        self.rows = np.array([row])

    def random(self) -> float:
        return float(self.streams.take(self.rows)[0])

    def integers(self, n: int) -> int:
        return int(pick(self.streams.take(self.rows), np.array([n]))[0])
