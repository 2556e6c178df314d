"""The batched engine gives every agent the episodes the single-agent engine gives it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs.chain_walk_batch import ChainWalkBatch, OneChainWalk
from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import TASK, AgentConfig, CuriousAgent
from tactile_rl.agent.batched_agent import CuriousAgentBatch
from tactile_rl.agent.skills import load_skills
from tactile_rl.agent.streams import StreamView, UniformStreams, pick

SEEDS = [11, 12, 13, 14]


def single_agent(config, seed, n_ex_skills=0, skills=None):
    abstractor = EqualDivision(config.k) if config.k else None
    agent = CuriousAgent(20, 2, config, abstractor, n_ex_skills=n_ex_skills)
    if skills is not None:
        load_skills(agent, dict(skills.named_buffers()))
    view = StreamView(UniformStreams([seed]), 0)  # the batched engine's draws
    agent.rng = agent.runner.rng = view  # type: ignore[assignment]
    return agent


def batch_of_agents(config, seeds, n_ex_skills=0):
    abstractor = EqualDivision(config.k, batch_shape=(len(seeds),)) if config.k else None
    return CuriousAgentBatch(20, 2, config, seeds, abstractor, n_ex_skills=n_ex_skills)


def assert_same_episode(batch_record, b, record):
    n = int(batch_record.count[b])
    samples = record.samples()
    assert n == len(record.state)
    for key, value in batch_record.samples().items():
        if key != "valid":
            np.testing.assert_array_equal(value[b, :n].numpy(), samples[key].numpy(), key)
    assert batch_record.visited[b].tolist() == record.visited
    assert int(batch_record.goals[b]) == record.goals


def assert_same_learner(batch, b, agent):
    for name, value in agent.model.named_buffers():
        torch.testing.assert_close(getattr(batch.model, name)[b], value, rtol=0, atol=1e-12)
    torch.testing.assert_close(batch.q[b], agent.q, rtol=0, atol=1e-12)
    assert torch.equal(batch.policy[b], agent.policy)


def test_curious_then_task_episodes_equal_single_agents_with_the_same_streams():
    config = AgentConfig(k=4, ex_skill_actions="primitives+explorer+inskills")
    singles = [single_agent(config, s) for s in SEEDS]
    worlds = [OneChainWalk(seed=100 + s) for s in SEEDS]
    batch = batch_of_agents(config, SEEDS)
    batch_world = ChainWalkBatch(seeds=[100 + s for s in SEEDS])
    for _ in range(25):
        record = batch.run_episode(batch_world)
        for b, (agent, world) in enumerate(zip(singles, worlds, strict=True)):
            assert_same_episode(record, b, agent.run_episode(world).record)
    for b, agent in enumerate(singles):
        assert_same_learner(batch, b, agent)
    assert batch.runner.calls_made > 0  # modules were called, not only primitives
    # The task with the saved skills: new decision streams and worlds.
    tasks = []
    for s, agent in zip(SEEDS, singles, strict=True):
        tasks.append(single_agent(config, 50 + s, n_ex_skills=1, skills=agent))
    task_batch = batch_of_agents(config, [50 + s for s in SEEDS], n_ex_skills=1)
    task_batch.load_skills(batch)
    worlds = [OneChainWalk(seed=200 + s) for s in SEEDS]
    batch_world = ChainWalkBatch(seeds=[200 + s for s in SEEDS])
    goals = 0
    for _ in range(12):
        record = task_batch.run_episode(batch_world, mode=TASK)
        goals += int(record.goals.sum())
        for b, (agent, world) in enumerate(zip(tasks, worlds, strict=True)):
            assert_same_episode(record, b, agent.run_episode(world, mode=TASK).record)
    for b, agent in enumerate(tasks):
        assert_same_learner(task_batch, b, agent)
    assert goals > 0


@pytest.mark.parametrize("actions", ["primitives", "primitives+explorer"])
def test_agents_without_inskills_equal_single_agents(actions):
    config = AgentConfig(k=0, ex_skill_actions=actions)
    singles = [single_agent(config, s, n_ex_skills=1) for s in SEEDS]
    worlds = [OneChainWalk(seed=300 + s) for s in SEEDS]
    batch = batch_of_agents(config, SEEDS, n_ex_skills=1)
    batch_world = ChainWalkBatch(seeds=[300 + s for s in SEEDS])
    for _ in range(10):
        record = batch.run_episode(batch_world, mode=TASK)
        for b, (agent, world) in enumerate(zip(singles, worlds, strict=True)):
            assert_same_episode(record, b, agent.run_episode(world, mode=TASK).record)
    for b, agent in enumerate(singles):
        assert_same_learner(batch, b, agent)


def test_an_agent_does_not_depend_on_its_batch():
    config = AgentConfig(k=3)
    big = batch_of_agents(config, [5, 6, 7])
    alone = batch_of_agents(config, [6])
    big_world, alone_world = ChainWalkBatch(seeds=[1, 2, 3]), ChainWalkBatch(seeds=[2])
    for _ in range(8):
        a, b = big.run_episode(big_world), alone.run_episode(alone_world)
        assert a.visited[1].tolist() == b.visited[0].tolist()
    torch.testing.assert_close(big.q[1], alone.q[0], rtol=0, atol=1e-12)


def test_streams_serve_each_member_its_own_sequence_across_refills():
    streams = UniformStreams([3, 4], block=5)
    first = [float(streams.take(np.array([0]))[0]) for _ in range(12)]
    both = [streams.take(np.array([0, 1])) for _ in range(3)]
    expected = np.random.default_rng(3).random(20)
    np.testing.assert_array_equal(first + [float(x[0]) for x in both], expected[:15])
    assert pick(np.array([0.0, 0.999, 0.5]), np.array([3, 3, 2])).tolist() == [0, 2, 1]


def test_the_chain_walk_batch_follows_the_chain_walk_rules():
    walk = ChainWalkBatch(seeds=list(range(2000)))
    walk.reset(np.arange(2000))
    state, sensor, reward = walk.step(np.ones(2000, dtype=np.int64))  # right from state 0
    share = {s: float((state == s).mean()) for s in (0, 1)}
    assert abs(share[1] - 0.8) < 0.03 and abs(share[0] - 0.2) < 0.03  # reverse reflects
    assert abs(float((sensor != state).mean()) - 0.1 * 19 / 20) < 0.02
    assert not reward.any()


def test_the_batched_engine_refuses_the_literal_reading():
    with pytest.raises(ValueError, match="literal"):
        batch_of_agents(AgentConfig(k=2).literal(), [0])
