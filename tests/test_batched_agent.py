"""One engine over a batch axis: an agent's episodes do not depend on the batch around it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import TASK, AgentConfig, CuriousAgent
from tactile_rl.agent.skills import load_skills
from tactile_rl.agent.streams import UniformStreams, pick
from tactile_rl.envs.chain_walk import ChainWalk, ChainWalkConfig

SEEDS = [11, 12, 13, 14]


def agents(config: AgentConfig, seeds: list[int], n_ex_skills: int = 0) -> CuriousAgent:
    shape = [len(seeds)] if len(seeds) > 1 else []
    abstractor = EqualDivision(config.k, batch_shape=shape) if config.k else None
    return CuriousAgent(20, 2, config, abstractor, n_ex_skills=n_ex_skills, seeds=seeds,
                        learn_key="state")


def assert_same_episode(batch_record, b, record):
    assert batch_record.agent(b) == record.agent(0)
    n = int(batch_record.count[b])
    assert n == int(record.count[0])
    for key, value in batch_record.samples().items():
        if key != "valid":
            np.testing.assert_array_equal(value[b, :n].numpy(), record.samples()[key][0, :n],
                                          key)


def assert_same_learner(batch, b, agent):
    for name, value in agent.model.named_buffers():
        torch.testing.assert_close(getattr(batch.model, name)[b], value[0], rtol=0, atol=1e-12)
    torch.testing.assert_close(batch.q[b], agent.q[0], rtol=0, atol=1e-12)
    assert torch.equal(batch.policy[b], agent.policy[0])


@pytest.mark.parametrize("literal", [False, True])
def test_curious_then_task_episodes_equal_single_agents_with_the_same_seeds(literal):
    config = AgentConfig(k=4, ex_skill_actions="primitives+explorer+inskills")
    if literal:
        config = config.literal()
    singles = [agents(config, [s]) for s in SEEDS]
    worlds = [ChainWalk(seeds=[100 + s]) for s in SEEDS]
    batch = agents(config, SEEDS)
    batch_world = ChainWalk(seeds=[100 + s for s in SEEDS])
    calls = 0
    for _ in range(25):
        record = batch.run_episode(batch_world).record
        calls += int(record.n_calls.sum())
        for b, (agent, world) in enumerate(zip(singles, worlds, strict=True)):
            assert_same_episode(record, b, agent.run_episode(world).record)
    for b, agent in enumerate(singles):
        assert_same_learner(batch, b, agent)
    assert calls > 0  # modules were called, not only primitives
    # The task with the saved skills: new decision streams and worlds.
    tasks = []
    for s, agent in zip(SEEDS, singles, strict=True):
        task_agent = agents(config, [50 + s], n_ex_skills=1)
        load_skills(task_agent, agent.state_dict())
        tasks.append(task_agent)
    task_batch = agents(config, [50 + s for s in SEEDS], n_ex_skills=1)
    load_skills(task_batch, batch.state_dict())
    worlds = [ChainWalk(seeds=[200 + s]) for s in SEEDS]
    batch_world = ChainWalk(seeds=[200 + s for s in SEEDS])
    goals = 0
    for _ in range(12):
        record = task_batch.run_episode(batch_world, mode=TASK).record
        goals += int(record.goals.sum())
        for b, (agent, world) in enumerate(zip(tasks, worlds, strict=True)):
            assert_same_episode(record, b, agent.run_episode(world, mode=TASK).record)
    for b, agent in enumerate(tasks):
        assert_same_learner(task_batch, b, agent)
    assert goals > 0


@pytest.mark.parametrize("actions", ["primitives", "primitives+explorer"])
def test_agents_without_inskills_equal_single_agents(actions):
    config = AgentConfig(k=0, ex_skill_actions=actions)
    singles = [agents(config, [s], n_ex_skills=1) for s in SEEDS]
    worlds = [ChainWalk(seeds=[300 + s]) for s in SEEDS]
    batch = agents(config, SEEDS, n_ex_skills=1)
    batch_world = ChainWalk(seeds=[300 + s for s in SEEDS])
    for _ in range(10):
        record = batch.run_episode(batch_world, mode=TASK).record
        for b, (agent, world) in enumerate(zip(singles, worlds, strict=True)):
            assert_same_episode(record, b, agent.run_episode(world, mode=TASK).record)
    for b, agent in enumerate(singles):
        assert_same_learner(batch, b, agent)


def test_a_skill_set_of_another_batch_size_is_refused():
    saved = agents(AgentConfig(k=3), [1, 2])
    task = agents(AgentConfig(k=3), [1], n_ex_skills=1)
    with pytest.raises(ValueError, match=r"holds 2 agents \(a run of several seeds"):
        load_skills(task, saved.state_dict())


def test_streams_serve_each_member_its_own_sequence_across_refills():
    streams = UniformStreams([3, 4], block=5)
    first = [float(streams.take(np.array([0]))[0]) for _ in range(7)]
    streams.reserve(4)  # tops member 0 up (3 unread) and fills member 1
    rest = [float(streams.take(np.array([0, 1]))[0]) for _ in range(8)]
    expected = np.random.default_rng(3).random(20)
    np.testing.assert_array_equal(first + rest, expected[:15])
    assert streams.take(np.array([1]))[0] == np.random.default_rng(4).random(10)[8]
    streams.reserve(12)  # wider than the block: the buffer grows, the sequence goes on
    np.testing.assert_array_equal(streams.buffer[0, streams.position[0]:][:5], expected[15:])
    assert pick(np.array([0.0, 0.999, 0.5]), np.array([3, 3, 2])).tolist() == [0, 2, 1]


def test_an_abstractor_that_does_not_fit_the_batch_is_refused():
    with pytest.raises(ValueError, match="batch_shape"):
        CuriousAgent(20, 2, AgentConfig(k=3), EqualDivision(3), seeds=[1, 2])


def run_with(config: AgentConfig) -> tuple[list, torch.Tensor]:
    """Curious then task episodes of two agents on a chain whose goal is near the start;
    every sample and the final Q."""
    seeds = [31, 32]
    agent = agents(config, seeds, n_ex_skills=1)
    world = ChainWalk(ChainWalkConfig(goal_states=(3, 4)), seeds=[41, 42])
    samples = []
    for episode in range(16):
        mode = "curious" if episode < 10 else TASK
        record = agent.run_episode(world, mode=mode).record
        samples.append({key: value.clone() for key, value in record.samples().items()})
    return samples, agent.q.clone()


def differs(a: tuple[list, torch.Tensor], b: tuple[list, torch.Tensor]) -> bool:
    if a[1].shape != b[1].shape or not torch.equal(a[1], b[1]):
        return True
    return any(x.keys() != y.keys() or any(not torch.equal(x[k], y[k]) for k in x)
               for x, y in zip(a[0], b[0], strict=True))


BASE = AgentConfig(k=3, ex_skill_actions="primitives+explorer+inskills", tau_z=8)


@pytest.mark.parametrize(("field", "value"), [
    ("k", 2), ("epsilon", 0.3), ("gamma", 0.8), ("r_x", 0.5), ("tau_e", 20), ("tau_z", 4),
    ("caller_cuts_callee", True), ("progressor_reward_per_step", False),
    ("explorer_optimism", False), ("ex_skill_actions", "primitives"),
    ("ex_skill_epsilon", 0.5), ("share_external_reward", True), ("epsilon_actions", "primitives"),
    ("max_policy_iterations", 1), ("ex_skill_goal", "termination"),
    ("explorer_reward", "count-bonus"), ("explorer_reward", "none"),
])
def test_every_agent_config_field_is_honoured_by_the_engine(field, value):
    import dataclasses

    assert getattr(BASE, field) != value
    assert differs(run_with(BASE), run_with(dataclasses.replace(BASE, **{field: value})))


def test_the_count_bonus_is_honoured_by_the_engine():
    import dataclasses

    counted = dataclasses.replace(BASE, explorer_reward="count-bonus")
    assert differs(run_with(counted), run_with(dataclasses.replace(counted, count_bonus=0.05)))


def test_every_agent_config_field_is_covered_by_that_test():
    import dataclasses

    tested = {"k", "epsilon", "gamma", "r_x", "tau_e", "tau_z", "caller_cuts_callee",
              "progressor_reward_per_step", "explorer_optimism", "ex_skill_actions",
              "ex_skill_epsilon", "share_external_reward", "epsilon_actions",
              "max_policy_iterations", "ex_skill_goal", "explorer_reward", "count_bonus",
              "model"}  # the model's fields: tests/test_markov_model
    assert {f.name for f in dataclasses.fields(AgentConfig)} == tested
