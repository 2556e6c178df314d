"""A step whose sensor reading was lost (``WorldStep.valid`` False, the real finger's lost
MEMS window): it counts for durations and tau_z and moves the state, but gives no cluster,
no primitive sample and nothing for the abstractor."""

from __future__ import annotations

import numpy as np
from scripted_world import ScriptedWorld, scripted_agent

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.envs.chain_walk import ChainWalk


class LossyScriptedWorld(ScriptedWorld):
    """Steps right along 10 states reading scripted sensor values; the steps in ``lost``
    (1-based) lose their reading."""

    def __init__(self, sensors: list[int], lost: set[int]) -> None:
        super().__init__([sensors])
        self.lost = lost

    def step(self, action):
        step = super().step(action)
        step.valid = np.array([int(self.t[0]) not in self.lost])
        return step


def run(lost: set[int], sensors=(2, 7, 7, 2), tau_z: int = 10):
    agent = scripted_agent(AgentConfig(k=2, tau_e=4, tau_z=tau_z))
    tried = np.ones((1, 10, agent.layout.n_actions), dtype=bool)
    world = LossyScriptedWorld(list(sensors), lost)
    return agent.runner.run(world, agent.layout.progressor, agent.q.numpy(), tried, 0.0,
                            agent.streams, agent.abstractor)


def test_a_lost_reading_raises_no_event_but_the_step_counts():
    # By hand: step 1 reads 2 (cluster 0), step 2 reads 7 (cluster 1) and ends I2 (own) after
    # 2 steps; I1 has seen its cluster 0 and ends with it. With step 2 lost, I2 sees cluster
    # 1 only at step 3: both calls last 3 steps, and the lost step is in them.
    i2_call, i1_call = run(set()).agent(0).calls[:2]
    assert (i2_call[2], i1_call[2]) == (2, 2)
    record = run({2})
    episode = record.agent(0)
    i2_call, i1_call = episode.calls[:2]
    assert (i2_call[2], i2_call[3], i1_call[2], i1_call[3]) == (3, "own", 3, "own")
    assert episode.visited == [1, 2, 3, 4]  # the state moved on the lost step
    assert episode.clusters == [0, -1, 1, 0] and episode.lost_windows == 1
    n = int(record.count[0])
    primitive = [(int(s), int(s2)) for s, a, s2 in zip(record.state[0, :n], record.action[0, :n],
                                                        record.next_state[0, :n], strict=True)
                 if a < 2]
    assert primitive == [(0, 1), (2, 3), (3, 4)]  # no sample of the lost (1, a, 2)


def test_a_tau_z_ending_right_after_a_lost_step_penalises_no_sample():
    # Every reading is 2 (cluster 0), and tau_z = 2: G -> I1 -> I2; I2 never sees its cluster
    # 1, so it ends by tau_z after steps 1-2 (I1, which saw cluster 0, ends with it), and again
    # after steps 3-4. Each tau_z ending fails I2's last (s, a): two failures. With step 2
    # lost, the first ending comes right after the lost step, whose (s, a) has no sample: only
    # the second is penalised.
    def failures(lost: set[int]) -> int:
        record = run(lost, sensors=(2, 2, 2, 2), tau_z=2)
        return int(record.failure[0, : record.count[0], 1].sum())

    assert failures(set()) == 2
    assert failures({2}) == 1


def test_lost_windows_on_the_chain_walk_keep_durations_and_drop_samples():
    class Lossy(ChainWalk):
        def step(self, action):
            step = super().step(action)
            self.steps = getattr(self, "steps", 0) + 1
            step.valid = np.array([self.steps % 4 != 0])
            return step

    config = AgentConfig(k=4, epsilon=1.0)
    agent = CuriousAgent(20, 2, config, EqualDivision(4), seeds=5, learn_key="state")
    world = Lossy(seeds=[5])
    for _ in range(2):
        world.steps = 0
        record = agent.run_episode(world).record
        episode = record.agent(0)
        lost = config.tau_e // 4
        assert len(episode.visited) == config.tau_e and episode.clusters.count(-1) == lost
        assert episode.lost_windows == lost
        n = int(record.count[0])
        assert int((record.action[0, :n] < 2).sum()) == config.tau_e - lost
        # The progressor's calls still cover every step, the lost ones included.
        assert sum(d for caller, _, d, _ in episode.calls
                   if caller == agent.layout.progressor) == config.tau_e
