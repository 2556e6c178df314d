"""The chain walk as the agent's inner loop sees it (``tactile_rl.agent.World``).

It calls the same plain-torch functions as :class:`envs.chain_walk.ChainWalkEnv` with the same
generator, so both give the same trajectories for the same seed (tested).
"""

from __future__ import annotations

from typing import Any

import torch

from envs.chain_walk import ChainWalkConfig, chain_walk_reset, chain_walk_step
from tactile_rl.agent.world import Observation


class ChainWalkWorld:
    """One chain walk, unbatched, for :class:`tactile_rl.agent.CuriousAgent`."""

    n_primitives = 2

    def __init__(self, config: ChainWalkConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else ChainWalkConfig()
        self.n_states = self.config.n_states
        self.generator = torch.Generator().manual_seed(seed)
        self._state = torch.tensor(self.config.start_state)

    def reset(self) -> Observation:
        state, sensor = chain_walk_reset((), self.config, self.generator)
        self._state = state
        return Observation(int(state), sensor, state, 0.0)

    def step(self, action: int) -> Observation:
        state, sensor, reward = chain_walk_step(self._state, torch.tensor(action), self.config,
                                                self.generator)
        self._state = state
        return Observation(int(state), sensor, state, float(reward))

    def state_dict(self) -> dict[str, Any]:
        return {"generator": self.generator.get_state(), "state": self._state.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.generator.set_state(state["generator"])
        self._state = state["state"].clone()
