"""Tabular worlds: the tables by hand, and the engine's compiled episode of them equal to the
step-by-step loop every other world goes through."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import TASK, AgentConfig, CuriousAgent, engine
from tactile_rl.agent.skills import load_skills
from tactile_rl.agent.tabular_world import TabularWorld, WorldTables
from tactile_rl.envs.chain_walk import ChainWalk, ChainWalkConfig


class SteppedInPython(ChainWalk):
    """The same walks, stepped through the engine's Python loop (``step`` is overridden)."""

    def step(self, action):
        return super().step(action)


def agents(k: int, seeds: list[int], **config) -> CuriousAgent:
    B = len(seeds)
    abstractor = None if k == 0 else (EqualDivision(k, batch_shape=[B]) if B > 1
                                      else EqualDivision(k))
    return CuriousAgent(20, 2, AgentConfig(k=k, **config), abstractor, seeds=seeds,
                        learn_key="state")


RECORD_FIELDS = ("state", "action", "next_state", "duration", "reward", "termination",
                 "failure", "count", "visited", "actions", "clusters", "valid",
                 "in_drawn_call", "calls", "n_calls", "external_reward", "goals", "start_state")


def assert_same_records(a, b) -> None:
    for name in RECORD_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert torch.equal(a.learn, b.learn)


@pytest.mark.parametrize("k, seeds, config", [
    (4, [3], {}),
    (7, [1, 2, 3], {"caller_cuts_callee": True}),
    (0, [5], {}),
    (4, [8, 9], {"epsilon": 0.5, "tau_z": 3}),
])
def test_the_compiled_episode_equals_the_python_loop(k, seeds, config):
    chain = ChainWalkConfig(p_sensor_noise=0.2)
    compiled, python = agents(k, seeds, **config), agents(k, seeds, **config)
    fast = ChainWalk(chain, seeds=[s + 11 for s in seeds])
    slow = SteppedInPython(chain, seeds=[s + 11 for s in seeds])
    assert engine._compiled(fast) and not engine._compiled(slow)  # the two paths
    for _ in range(12):
        assert_same_records(compiled.run_episode(fast).record, python.run_episode(slow).record)
    assert torch.equal(compiled.q, python.q)
    np.testing.assert_array_equal(fast.state, slow.state)


def test_the_compiled_task_episode_equals_the_python_loop():
    curious = agents(4, [4])
    world = ChainWalk(seeds=[40])
    for _ in range(20):
        curious.run_episode(world)
    config = AgentConfig(k=4, ex_skill_actions="primitives+explorer+inskills",
                         share_external_reward=True, epsilon_actions="primitives")
    pair = []
    for _ in range(2):
        task = CuriousAgent(20, 2, config, EqualDivision(4), n_ex_skills=1, seeds=7,
                            learn_key="state")
        load_skills(task, curious.state_dict())
        pair.append(task)
    fast, slow = ChainWalk(seeds=[70]), SteppedInPython(seeds=[70])
    for _ in range(10):
        a = pair[0].run_episode(fast, mode=TASK).record
        b = pair[1].run_episode(slow, mode=TASK).record
        assert_same_records(a, b)
    assert a.goals.sum() > 0  # the task was met at least once


def three_states(noise: float = 0.0) -> WorldTables:
    """0 -a0-> 1 always; 0 -a1-> 2 with probability 0.25, else stays; 1, 2 -any-> 0."""
    next_state = np.array([[[1, 1], [2, 0]], [[0, 0], [0, 0]], [[0, 0], [0, 0]]])
    cumulative = np.array([[[np.inf, np.inf], [0.25, np.inf]],
                           [[np.inf, np.inf], [np.inf, np.inf]],
                           [[np.inf, np.inf], [np.inf, np.inf]]])
    return WorldTables(next_state, cumulative, np.array([0.0, 0.0, 1.0]), noise, 0)


def test_a_tabular_world_follows_its_tables():
    world = TabularWorld(three_states(), seeds=list(range(4000)))
    world.reset(np.arange(4000))
    step = world.step(np.ones(4000, dtype=np.int64))
    assert set(np.unique(step.state)) == {0, 2}
    assert abs(float((step.state == 2).mean()) - 0.25) < 0.03
    np.testing.assert_array_equal(step.reward, (step.state == 2).astype(float))
    np.testing.assert_array_equal(step.observation["sensor"].numpy(), step.state)  # no noise
    back = world.step(np.zeros(4000, dtype=np.int64))
    np.testing.assert_array_equal(back.state[step.state == 2], 0)
    np.testing.assert_array_equal(back.state[step.state == 0], 1)


def test_a_noisy_reading_is_uniform_over_the_states():
    world = TabularWorld(three_states(noise=0.3), seeds=list(range(6000)))
    world.reset(np.arange(6000))
    step = world.step(np.zeros(6000, dtype=np.int64))  # every member moves to state 1
    reading = step.observation["sensor"].numpy()
    assert (step.state == 1).all()
    assert abs(float((reading != 1).mean()) - 0.3 * 2 / 3) < 0.02
    for other in (0, 2):
        assert abs(float((reading == other).mean()) - 0.1) < 0.015


def test_bad_tables_and_actions_are_refused():
    tables = three_states()
    with pytest.raises(ValueError, match="next_state must lie in"):
        WorldTables(tables.next_state + 5, tables.cumulative, tables.reward, 0.0, 0)
    with pytest.raises(ValueError, match="cumulative has shape"):
        WorldTables(tables.next_state, tables.cumulative[:, :1], tables.reward, 0.0, 0)
    with pytest.raises(ValueError, match="noise"):
        WorldTables(tables.next_state, tables.cumulative, tables.reward, 1.5, 0)
    with pytest.raises(ValueError, match="start_state"):
        WorldTables(tables.next_state, tables.cumulative, tables.reward, 0.0, 3)
    with pytest.raises(ValueError, match="actions must lie in"):
        TabularWorld(tables).step(np.array([2]))
