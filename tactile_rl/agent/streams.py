"""Independent random streams for a batch of agents (or worlds), one per member.

Each member draws uniforms in [0, 1) from its own ``numpy`` generator, served from a block
that is refilled when used up, so a member's sequence does not depend on how many others
there are or on how many draws they make: the batched engine gives every agent the
decisions it would make alone with the same seed (tested).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

BLOCK = 1024
"""Uniforms drawn per refill of one member's block."""


class UniformStreams:
    """One stream of uniforms per member, seeded by ``seeds``.

    Each member's uniforms are its generator's doubles in order, served from a buffer row
    that is topped up (:meth:`reserve`) before it can run out, so the sequence a member sees
    does not depend on the block size, on the other members or on when it is topped up. The
    compiled engine reads ``buffer[row, position[row]]`` and advances ``position`` itself.
    """

    def __init__(self, seeds: Sequence[int], block: int = BLOCK) -> None:
        if len(seeds) == 0:
            raise ValueError("UniformStreams needs at least one seed")
        if block < 1:
            raise ValueError(f"block must be >= 1, got {block}")
        self.generators = [np.random.default_rng(int(seed)) for seed in seeds]
        self.block = block
        self.buffer = np.zeros((len(seeds), block))
        self.position = np.full(len(seeds), block, dtype=np.int64)  # every row starts used up

    def __len__(self) -> int:
        return len(self.generators)

    def reserve(self, n: int) -> None:
        """Make sure every member has at least ``n`` unread uniforms."""
        width = self.buffer.shape[1]
        if width >= n and int(self.position.max()) <= width - n:
            return  # every member has n unread uniforms (the common case: one check)
        if width < n:  # widen the buffer, keeping every member's unread values
            wider = np.zeros((len(self), n))
            for row in range(len(self)):
                rest = int(width - self.position[row])
                wider[row, n - rest:] = self.buffer[row, self.position[row]:]
                self.position[row] = n - rest
            self.buffer, width = wider, int(n)
        for member in np.flatnonzero(width - self.position < n):
            rest = int(width - self.position[member])
            self.buffer[member, :rest] = self.buffer[member, self.position[member]:]
            self.buffer[member, rest:] = self.generators[member].random(width - rest)
            self.position[member] = 0

    def take_many(self, n: int) -> np.ndarray:
        """The next ``n`` uniforms of every member, ``[n, members]`` (member by member in
        order: the same values as ``n`` calls of :meth:`take` on every member)."""
        self.reserve(n)
        index = self.position[:, None] + np.arange(n)[None, :]
        values = np.take_along_axis(self.buffer, index, axis=1).T
        self.position += n
        return values

    def take(self, rows: np.ndarray) -> np.ndarray:
        """The next uniform of each member in ``rows`` (distinct indices), ``[len(rows)]``."""
        width = self.buffer.shape[1]
        for row in rows[self.position[rows] >= width]:
            self.buffer[row] = self.generators[row].random(width)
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
        self.buffer = np.array(state["buffer"], dtype=np.float64)
        self.position = np.array(state["position"], dtype=np.int64)


def pick(u: np.ndarray, n: np.ndarray) -> np.ndarray:
    """A uniform draw from ``range(n)`` for each ``u`` in [0, 1): ``floor(u n)``."""
    return np.minimum((u * n).astype(np.int64), n - 1)
