"""The engine drives a TorchRL env it does not know: one written here, B = 3."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, OneHot, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.utils import check_env_specs

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.agent.torchrl_world import TorchRLWorld


class Ring(EnvBase):
    """B walkers on a ring of 4 cells: action 0 stays, 1 steps +1 (mod 4); one-hot cells;
    the episode ends (done) on arriving in cell 3, and the reward there is 1."""

    def __init__(self, batch: int) -> None:
        super().__init__(batch_size=torch.Size([batch]))
        shape = self.batch_size
        self.observation_spec = Composite(cell=OneHot(4, shape=(*shape, 4), dtype=torch.long),
                                          shape=shape)
        self.action_spec = Categorical(2, shape=shape, dtype=torch.long)
        self.reward_spec = Unbounded(shape=(*shape, 1))
        flag = Categorical(2, shape=(*shape, 1), dtype=torch.bool)
        self.done_spec = Composite(done=flag.clone(), terminated=flag.clone(), shape=shape)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        cell = torch.zeros(*self.batch_size, 4, dtype=torch.long)
        cell[..., 0] = 1
        flag = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        return TensorDict({"cell": cell, "done": flag, "terminated": flag.clone()},
                          batch_size=self.batch_size)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        index = tensordict["cell"].argmax(-1)
        index = (index + tensordict["action"]) % 4
        done = (index == 3).unsqueeze(-1)
        return TensorDict({"cell": torch.nn.functional.one_hot(index, 4),
                           "reward": done.float(), "done": done, "terminated": done.clone()},
                          batch_size=self.batch_size)

    def _set_seed(self, seed: int | None) -> None:
        pass


def test_the_test_env_is_a_valid_torchrl_env():
    check_env_specs(Ring(3))


def test_samples_from_a_foreign_env_match_the_hand_computed_ones():
    world = TorchRLWorld(Ring(3), state_key="cell")
    assert (world.n_states, world.n_primitives, world.batch_size) == (4, 2, 3)
    config = AgentConfig(k=2, tau_e=4, tau_z=10, epsilon=0.0)
    abstractor = EqualDivision(2, batch_shape=[3])
    abstractor.update(torch.arange(4).expand(3, 4))  # cells 0-1: cluster 0, 2-3: cluster 1
    agent = CuriousAgent(4, 2, config, abstractor, seeds=[1, 2, 3], sensor_key="state",
                         learn_key="state")
    layout = agent.layout
    agent.q.zero_()
    # Agent 0: G calls I2, which steps. Agent 1: G calls I1, which stays. Agent 2: G calls
    # I2, which stays.
    agent.q[0, layout.progressor, :, layout.inskill_action(1)] = 1.0
    agent.q[0, 1, :, 1] = 1.0
    agent.q[1, layout.progressor, :, layout.inskill_action(0)] = 1.0
    agent.q[1, 0, :, 0] = 1.0
    agent.q[2, layout.progressor, :, layout.inskill_action(1)] = 1.0
    agent.q[2, 1, :, 0] = 1.0
    tried = np.ones((3, 4, layout.n_actions), dtype=bool)
    record = agent.runner.run(world, layout.progressor, agent.q.numpy(), tried, 0.0,
                              agent.streams, agent.abstractor, "state", "state")
    I1, I2 = layout.inskill_action(0), layout.inskill_action(1)

    def samples(b):
        n = int(record.count[b])
        return [(int(record.state[b, i]), int(record.action[b, i]), int(record.next_state[b, i]),
                 int(record.duration[b, i]), record.reward[b, i].tolist())
                for i in range(n)]

    # Agent 0 steps 0 -> 1 -> 2 (cluster 1: I2 ends after 2 steps), then G calls I2 again in
    # cell 2: 2 -> 3 (cluster 1 again; the ring's episode ends and resets to cell 0), then
    # I2 from cell 0: 0 -> 1, cut by the episode end.
    assert samples(0) == [(0, 1, 1, 1, [1.0, 0.0]), (1, 1, 2, 1, [0.0, 1.0]),
                          (0, I2, 2, 2, [1.0, 1.0]), (2, 1, 3, 1, [0.0, 1.0]),
                          (2, I2, 3, 1, [0.0, 1.0]), (0, 1, 1, 1, [1.0, 0.0]),
                          (0, I2, 1, 1, [1.0, 0.0])]
    # Agent 1 stays in cell 0: cluster 0 at every step, I1 ends each time.
    assert samples(1) == [(0, 0, 0, 1, [1.0, 0.0]), (0, I1, 0, 1, [1.0, 0.0])] * 4
    # Agent 2 stays in cell 0 and never sees cluster 1: I2 runs the whole episode, cut.
    assert samples(2) == [(0, 0, 0, 1, [1.0, 0.0])] * 4 + [(0, I2, 0, 4, [1.0, 0.0])]
    assert record.visited.tolist() == [[1, 2, 3, 1], [0, 0, 0, 0], [0, 0, 0, 0]]
    assert record.external_reward.tolist() == [1.0, 0.0, 0.0]


def test_a_continuous_action_env_is_refused_by_name():
    class Continuous(Ring):
        def __init__(self) -> None:
            super().__init__(1)
            self.action_spec = Unbounded(shape=(1,))

    with pytest.raises(ValueError, match="action spec must be discrete"):
        TorchRLWorld(Continuous(), state_key="cell")
    with pytest.raises(ValueError, match="no observation 'position'"):
        TorchRLWorld(Ring(1), state_key="position")
