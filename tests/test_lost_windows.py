"""A step whose sensor reading was lost (``Observation.valid`` False, the real finger's lost
MEMS window): it counts for durations and tau_z and moves the state, but gives no cluster,
no primitive sample and nothing for the abstractor (issue 15; the engine's minimal rule)."""

from __future__ import annotations

import numpy as np
import torch

from envs.chain_world import ChainWalkWorld
from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent, Observation


class LossyScriptedWorld:
    """Steps right along 10 states reading scripted sensor values; the steps in ``lost``
    (1-based) lose their reading."""

    n_primitives = 2
    n_states = 10

    def __init__(self, sensors: list[int], lost: set[int]) -> None:
        self.sensors, self.lost, self.t = sensors, lost, 0

    def reset(self) -> Observation:
        self.t = 0
        return Observation(0, torch.tensor(0), torch.tensor(0))

    def step(self, action: int) -> Observation:
        sensor = self.sensors[self.t]
        self.t += 1
        state = min(self.t, self.n_states - 1)
        if self.t in self.lost:
            nan = torch.tensor(float("nan"))
            return Observation(state, nan, nan, valid=False)
        return Observation(state, torch.tensor(sensor), torch.tensor(sensor))

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass


def scripted_agent() -> CuriousAgent:
    """k = 2 inSkills over sensor values 0..9 (cluster 0: 0-4, 1: 5-9); the progressor calls
    I1, I1 calls I2, I2 steps right."""
    abstractor = EqualDivision(2)
    abstractor.update(torch.arange(10))
    agent = CuriousAgent(10, 2, AgentConfig(k=2, tau_e=4, tau_z=10), abstractor)
    layout = agent.layout
    agent.q.zero_()
    agent.q[layout.progressor, :, layout.inskill_action(0)] = 1.0
    agent.q[0, :, layout.inskill_action(1)] = 1.0
    agent.q[1, :, 1] = 1.0
    return agent


def run(lost: set[int]):
    agent = scripted_agent()
    tried = np.ones((10, agent.layout.n_actions), dtype=bool)
    world = LossyScriptedWorld([2, 7, 7, 2], lost)
    return agent.runner.run(world, agent.layout.progressor, agent.q.numpy(), tried, epsilon=0.0)


def test_a_lost_reading_raises_no_event_but_the_step_counts():
    # By hand: step 1 reads 2 (cluster 0), step 2 reads 7 (cluster 1) and ends I2 (own) after
    # 2 steps; I1 has seen its cluster 0 and ends with it. With step 2 lost, I2 sees cluster
    # 1 only at step 3: both calls last 3 steps, and the lost step is in them.
    (i2_call, i1_call) = run(set()).calls[:2]
    assert (i2_call[2], i1_call[2]) == (2, 2)
    record = run({2})
    i2_call, i1_call = record.calls[:2]
    assert (i2_call[2], i2_call[3], i1_call[2], i1_call[3]) == (3, "own", 3, "own")
    assert record.visited == [1, 2, 3, 4]  # the state moved on the lost step
    assert record.clusters == [0, -1, 1, 0]
    assert [float(t) for t in record.truths] == [2.0, 7.0, 2.0]  # the abstractor's update
    primitive = [(s, s2) for s, a, s2, d in zip(record.state, record.action, record.next_state,
                                                record.duration, strict=True) if a < 2]
    assert primitive == [(0, 1), (2, 3), (3, 4)]  # no sample of the lost (1, a, 2)


def test_lost_windows_on_the_chain_walk_keep_durations_and_drop_samples():
    class Lossy(ChainWalkWorld):
        def step(self, action: int) -> Observation:
            out = super().step(action)
            self.steps = getattr(self, "steps", 0) + 1
            return out if self.steps % 4 else Observation(out.state, out.sensor, out.truth,
                                                          valid=False)

    config = AgentConfig(k=4, epsilon=1.0)
    agent = CuriousAgent(20, 2, config, EqualDivision(4), seed=5)
    world = Lossy(seed=5)
    for _ in range(2):
        world.steps = 0
        record = agent.run_episode(world).record
        lost = config.tau_e // 4
        assert len(record.visited) == config.tau_e and record.clusters.count(-1) == lost
        assert len(record.truths) == config.tau_e - lost
        assert sum(1 for a in record.action if a < 2) == config.tau_e - lost
        # The progressor's calls still cover every step, the lost ones included.
        assert sum(d for caller, _, d, _ in record.calls
                   if caller == agent.layout.progressor) == config.tau_e
