"""Finite worlds given by tables, which the engine runs compiled (docs/design.md#one-engine).

A :class:`WorldTables` holds a finite world's dynamics: for each state and primitive a short
list of outcomes (next states) with their cumulative probabilities, the external reward for
arriving in each state, and a sensor that reads the state except with probability ``noise``,
when it reads a state drawn uniformly. The chain walk is one (``tactile_rl.envs.chain_walk``); any
finite
MDP with such a sensor can be written so.

A :class:`TabularWorld` is B members of one such world, each drawing from its own random
stream. It is an ordinary :class:`tactile_rl.agent.world.World` (its step is the compiled
:func:`tactile_rl.kernels.tabular_episode.tabular_step`), and the engine runs a whole episode
of it, and of an equal-division abstractor, in one compiled call
(:func:`tactile_rl.kernels.tabular_episode.run_episode`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from tactile_rl.agent.streams import UniformStreams
from tactile_rl.agent.world import WorldStep
from tactile_rl.kernels.tabular_episode import DRAWS_PER_STEP, tabular_step


@dataclass(frozen=True)
class WorldTables:
    """A finite world's dynamics in tables.

    Attributes:
        next_state: int64 ``[S, P, J]``, outcome j's next state from (s, a).
        cumulative: float64 ``[S, P, J]``, the probability of outcomes 0..j; a uniform draw u
            selects the first j with ``u < cumulative[s, a, j]`` (the last outcome otherwise).
        reward: float64 ``[S]``, the external reward for arriving in each state.
        noise: the probability that the sensor reads a uniformly drawn state.
        start_state: where every member starts after a reset.
    """

    next_state: np.ndarray
    cumulative: np.ndarray
    reward: np.ndarray
    noise: float
    start_state: int

    def __post_init__(self) -> None:
        for name, dtype in (("next_state", np.int64), ("cumulative", np.float64),
                            ("reward", np.float64)):
            object.__setattr__(self, name, np.array(getattr(self, name), dtype=dtype))
        S = self.reward.shape[0]
        if self.next_state.ndim != 3 or self.next_state.shape[0] != S:
            raise ValueError(f"next_state must be [S, P, J] with S = {S} (the reward's), got "
                             f"{self.next_state.shape}")
        if self.cumulative.shape != self.next_state.shape:
            raise ValueError(f"cumulative has shape {self.cumulative.shape}, next_state "
                             f"{self.next_state.shape}")
        if self.next_state.min() < 0 or self.next_state.max() >= S:
            raise ValueError(f"next_state must lie in [0, {S})")
        if not 0.0 <= self.noise <= 1.0:
            raise ValueError(f"noise must be in [0, 1], got {self.noise}")
        if not 0 <= self.start_state < S:
            raise ValueError(f"start_state must lie in [0, {S}), got {self.start_state}")
        for name in ("next_state", "cumulative", "reward"):
            getattr(self, name).setflags(write=False)

    @property
    def n_states(self) -> int:
        return int(self.reward.shape[0])

    @property
    def n_primitives(self) -> int:
        return int(self.next_state.shape[1])


class TabularWorld:
    """``len(seeds)`` members of the world ``tables``, stepped together.

    Observations: ``state`` (the true state) and ``sensor`` (the reading), long ``[B]``. A
    reset puts members at the start state, where the reading is the state itself.
    """

    def __init__(self, tables: WorldTables, seeds: Sequence[int] = (0,)) -> None:
        self.tables = tables
        self.n_states, self.n_primitives = tables.n_states, tables.n_primitives
        self.streams = UniformStreams(seeds)
        self.batch_size = len(seeds)
        self.state = np.full(self.batch_size, tables.start_state, dtype=np.int64)

    def reset(self, rows: np.ndarray) -> WorldStep:
        """Put members ``rows`` back at the start state."""
        self.state[rows] = self.tables.start_state
        state = self.state[rows].copy()
        reading = torch.from_numpy(state)
        return WorldStep(state, {"state": reading, "sensor": reading}, np.zeros(len(state)))

    def step(self, action: np.ndarray) -> WorldStep:
        """Apply one primitive per member (``[B]``)."""
        action = np.ascontiguousarray(action, dtype=np.int64).reshape(self.batch_size)
        if action.min() < 0 or action.max() >= self.n_primitives:
            raise ValueError(f"actions must lie in [0, {self.n_primitives}), got "
                             f"{action.tolist()}")
        B, tables = self.batch_size, self.tables
        self.streams.reserve(DRAWS_PER_STEP)
        next_state = np.empty(B, dtype=np.int64)
        reading = np.empty(B, dtype=np.int64)
        reward = np.empty(B)
        tabular_step(tables.next_state, tables.cumulative, tables.reward, float(tables.noise),
                     self.state, action, self.streams.buffer, self.streams.position,
                     next_state, reading, reward)
        return WorldStep(next_state, {"state": torch.from_numpy(next_state.copy()),
                                      "sensor": torch.from_numpy(reading)}, reward)

    def state_dict(self) -> dict[str, Any]:
        streams = self.streams.state_dict()
        return {"generators": streams["generators"],
                "buffer": torch.from_numpy(streams["buffer"]),
                "position": torch.from_numpy(streams["position"]),
                "state": torch.from_numpy(self.state.copy())}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.streams.load_state_dict({"generators": state["generators"],
                                      "buffer": state["buffer"].numpy(),
                                      "position": state["position"].numpy()})
        self.state[...] = state["state"].numpy()
