"""Many independent chain walks stepped together, for the batched curious agents.

The dynamics are those of :mod:`envs.chain_walk` (reverse with ``p_reverse``, no effect with
``p_stay``, reflecting ends, a sensor reading replaced with ``p_sensor_noise`` by a uniform
state). Each walk draws from its own stream (:class:`tactile_rl.agent.streams.UniformStreams`),
three uniforms per step: the move, whether the sensor is noisy, and the noisy reading. So a walk
follows the same trajectory whatever the batch around it; :class:`OneChainWalk` is one walk as
the single agent's :class:`tactile_rl.agent.World`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from envs.chain_walk import RIGHT, ChainWalkConfig
from tactile_rl.agent.streams import UniformStreams, pick
from tactile_rl.agent.world import Observation


class ChainWalkBatch:
    """``len(seeds)`` chain walks; states are numpy int arrays of shape ``[B]``."""

    n_primitives = 2

    def __init__(self, config: ChainWalkConfig | None = None, seeds: Sequence[int] = (0,)) -> None:
        self.config = config if config is not None else ChainWalkConfig()
        self.n_states = self.config.n_states
        self.streams = UniformStreams(seeds)
        self.size = len(seeds)
        self.state = np.full(self.size, self.config.start_state, dtype=np.int64)
        self._goal = np.zeros(self.n_states, dtype=bool)
        self._goal[list(self.config.goal_states)] = True
        self._all = np.arange(self.size)

    def reset(self, rows: np.ndarray) -> np.ndarray:
        """Put walks ``rows`` back at the start state; returns their states."""
        self.state[rows] = self.config.start_state
        return self.state[rows].copy()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply one primitive per walk (``[B]``, 0 left, 1 right).

        Returns:
            ``(state, sensor, reward)``, each ``[B]``; reward 1.0 in a goal state.
        """
        config = self.config
        draw = self.streams.take(self._all)
        move = np.where(action == RIGHT, 1, -1)
        move = np.where(draw < config.p_reverse, -move, move)
        stay = (draw >= config.p_reverse) & (draw < config.p_reverse + config.p_stay)
        move = np.where(stay, 0, move)
        self.state = np.clip(self.state + move, 0, self.n_states - 1)
        noisy = self.streams.take(self._all) < config.p_sensor_noise
        random_state = pick(self.streams.take(self._all), np.full(self.size, self.n_states))
        sensor = np.where(noisy, random_state, self.state)
        return self.state.copy(), sensor, self._goal[self.state].astype(np.float64)


class OneChainWalk:
    """One walk of a :class:`ChainWalkBatch` of size 1, as a single agent's world."""

    n_primitives = 2

    def __init__(self, config: ChainWalkConfig | None = None, seed: int = 0) -> None:
        self.batch = ChainWalkBatch(config, [seed])
        self.n_states = self.batch.n_states

    def reset(self) -> Observation:
        state = int(self.batch.reset(np.array([0]))[0])
        return Observation(state, torch.tensor(state), torch.tensor(state), 0.0)

    def step(self, action: int) -> Observation:
        state, sensor, reward = self.batch.step(np.array([action]))
        return Observation(int(state[0]), torch.tensor(int(sensor[0])), torch.tensor(int(state[0])),
                           float(reward[0]))

    def state_dict(self) -> dict[str, Any]:
        return {"streams": self.batch.streams.state_dict(), "state": self.batch.state.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.batch.streams.load_state_dict(state["streams"])
        self.batch.state[...] = state["state"]
