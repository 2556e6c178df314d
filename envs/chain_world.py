"""The chain walk as the agent's inner loop sees it (``tactile_rl.agent.World``).

It draws from its generator exactly as :class:`envs.chain_walk.ChainWalkEnv` does, so both give
the same trajectories for the same seed (tested).
"""

from __future__ import annotations

from typing import Any

import torch

from envs.chain_walk import RIGHT, ChainWalkConfig, chain_walk_reset
from tactile_rl.agent.world import Observation


class ChainWalkWorld:
    """One chain walk, unbatched, for :class:`tactile_rl.agent.CuriousAgent`."""

    n_primitives = 2

    def __init__(self, config: ChainWalkConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else ChainWalkConfig()
        self.n_states = self.config.n_states
        self.generator = torch.Generator().manual_seed(seed)
        self._state = torch.tensor(self.config.start_state)
        self._goal = frozenset(self.config.goal_states)

    def reset(self) -> Observation:
        state, sensor = chain_walk_reset((), self.config, self.generator)
        self._state = state
        return Observation(int(state), sensor, state, 0.0)

    def step(self, action: int) -> Observation:
        """:func:`chain_walk_step` for one agent in plain Python: the same draws from the same
        generator in the same order, so the same trajectory (tested), at a fraction of the
        cost of tensor ops on 0-d tensors."""
        config = self.config
        draw = float(torch.rand((), generator=self.generator))
        move = 1 if action == RIGHT else -1
        if draw < config.p_reverse:
            move = -move
        elif draw < config.p_reverse + config.p_stay:
            move = 0
        state = min(max(int(self._state) + move, 0), config.n_states - 1)
        noisy = float(torch.rand((), generator=self.generator)) < config.p_sensor_noise
        random_state = int(torch.randint(config.n_states, (), generator=self.generator))
        sensor = random_state if noisy else state
        self._state = torch.tensor(state)
        reward = 1.0 if state in self._goal else 0.0
        return Observation(state, torch.tensor(sensor), self._state, reward)

    def state_dict(self) -> dict[str, Any]:
        return {"generator": self.generator.get_state(), "state": self._state.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.generator.set_state(state["generator"])
        self._state = state["state"].clone()
