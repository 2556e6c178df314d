"""Worlds and agents written only for the tests: scripted readings and rewards, B members,
and an agent whose Q-values script its calls."""

from __future__ import annotations

import numpy as np
import torch

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.agent.world import WorldStep


class ScriptedWorld:
    """Each step moves every member one state right and reads its next scripted sensor value
    (and external reward)."""

    n_primitives = 2

    def __init__(self, sensors: list[list[int]], rewards: list[list[float]] | None = None,
                 n_states: int = 10) -> None:
        self.sensors = np.array(sensors, dtype=np.int64)  # [B, T]
        self.rewards = (np.zeros(self.sensors.shape) if rewards is None
                        else np.array(rewards, dtype=np.float64))
        self.batch_size = self.sensors.shape[0]
        self.n_states = n_states
        self.t = np.zeros(self.batch_size, dtype=np.int64)

    def reset(self, rows: np.ndarray) -> WorldStep:
        self.t[rows] = 0
        zero = np.zeros(len(rows), dtype=np.int64)
        return WorldStep(zero, {"sensor": torch.from_numpy(zero)}, np.zeros(len(rows)))

    def step(self, action: np.ndarray) -> WorldStep:
        rows = np.arange(self.batch_size)
        sensor = self.sensors[rows, self.t]
        reward = self.rewards[rows, self.t]
        self.t += 1
        state = np.minimum(self.t, self.n_states - 1)
        return WorldStep(state, {"sensor": torch.from_numpy(sensor)}, reward)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


def scripted_agent(config: AgentConfig, n_ex_skills: int = 0) -> CuriousAgent:
    """k = 2 inSkills over sensor values 0..9 (cluster 0: 0-4, cluster 1: 5-9), whose Q-values
    make G call I1, I1 call I2, and I2 step right."""
    abstractor = EqualDivision(2)
    abstractor.update(torch.arange(10))
    agent = CuriousAgent(10, 2, config, abstractor, n_ex_skills=n_ex_skills)
    layout = agent.layout
    agent.q.zero_()
    agent.q[0, layout.progressor, :, layout.inskill_action(0)] = 1.0
    agent.q[0, 0, :, layout.inskill_action(1)] = 1.0
    agent.q[0, 1, :, 1] = 1.0
    return agent
