"""The agent's module solver equals the generic tabular LSPI on the stacked module rewards."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import TASK, AgentConfig, CuriousAgent
from tactile_rl.agent.solve import solve_modules
from tactile_rl.config import ModelConfig
from tactile_rl.envs.chain_walk import ChainWalk
from tactile_rl.lspi import model_terms, policy_iteration
from tactile_rl.markov_model import AugmentedMarkovModel


def trained_agent(config, seed, episodes=6, task_episodes=3):
    agent = CuriousAgent(20, 2, config, EqualDivision(config.k), n_ex_skills=1, seeds=seed,
                         learn_key="state")
    world = ChainWalk(seeds=[seed])
    for _ in range(episodes):
        agent.run_episode(world)
    for _ in range(task_episodes):
        agent.run_episode(world, mode=TASK)
    return agent


def module_rewards(agent):
    """Every module's r and z, ``[modules, S, A, S]`` each, written from
    docs/design.md#module-problems for the test (agent 0): the inSkills' and exSkills' from
    the model, the explorer's exp(-c(s')) over the primitives' arrivals, the progressor's per
    call (progress, or r_x)."""
    layout, model = agent.layout, agent.model
    S, A, k = agent.n_states, layout.n_actions, layout.k
    shape = (S, A, S)
    arrivals = model.counts[0, :, : layout.n_primitives].sum(dim=(0, 1))  # [S']
    explorer = torch.exp(-arrivals).expand(shape)
    per_call = torch.zeros(A, dtype=torch.float64)
    per_call[layout.n_primitives:layout.n_primitives + k] = model.progress()[0, :k]
    per_call[layout.explorer_action] = agent.config.r_x
    progressor = per_call[None, :, None].expand(shape)
    zero = torch.zeros(shape, dtype=torch.float64)
    rewards = [*model.r[0, :k], explorer, progressor, *model.r[0, k:]]
    terminations = [*model.z[0, :k], zero, zero, *model.z[0, k:]]
    return torch.stack(rewards), torch.stack(terminations)


def generic_terms(agent):
    config, layout = agent.config, agent.layout
    reward, termination = module_rewards(agent)
    rate = [m == layout.progressor and config.progressor_reward_per_step
            for m in range(layout.n_modules)]
    optimistic = [m == layout.explorer and config.explorer_optimism
                  for m in range(layout.n_modules)]
    return model_terms(agent.model.p[0], agent.model.d[0], reward, termination, gamma=config.gamma,
                       rate=rate, optimistic=optimistic, primitive=layout.primitive_mask())


@pytest.mark.parametrize("literal", [False, True])
def test_the_module_solver_equals_the_generic_fast_path(literal):
    config = AgentConfig(k=4, ex_skill_actions="primitives+explorer+inskills")
    agent = trained_agent(config.literal() if literal else config, seed=3)
    config, layout = agent.config, agent.layout
    expected = generic_terms(agent)
    assert expected.R_sa.abs().sum() > 0 and (expected.dense_T() > 0).sum() > 100
    progress = agent.model.progress()[:, : config.k]
    allowed = layout.static_actions().unsqueeze(1)
    reference = policy_iteration(expected, allowed, max_iterations=200)
    solved = solve_modules(agent.model, layout, config, progress)
    assert bool(reference.converged.all()) and bool(solved.converged.all())
    torch.testing.assert_close(solved.q[0], reference.q, rtol=0, atol=1e-9)
    assert torch.equal(solved.policy[0], reference.policy)
    warm = solve_modules(agent.model, layout, config, progress, start_policy=solved.policy)
    assert int(warm.iterations.max()) == 1  # a converged policy is stable at once
    torch.testing.assert_close(warm.q[0], reference.q, rtol=0, atol=1e-9)


def test_per_state_progress_pays_the_progressor_r_j_of_the_calling_state():
    # The generic solver with the progressor's reward for calling inSkill j in state s set by
    # hand to r_j(s) = sum over a, s' of |p dq_j|, computed here from the model's tensors.
    config = AgentConfig(k=4, model=ModelConfig(progress="per-state"))
    agent = trained_agent(config, seed=5)
    config, layout = agent.config, agent.layout
    k, P = config.k, layout.n_primitives
    model = agent.model
    r_j = (model.p[0].unsqueeze(0) * model.dq[0, :k]).abs().sum(dim=(-2, -1))  # [k, S]
    torch.testing.assert_close(model.state_progress()[0, :, :k].T, r_j, rtol=0, atol=1e-15)
    assert float(r_j.std(dim=1).min()) > 0  # the reward differs between states
    reward, termination = module_rewards(agent)
    for j in range(k):
        reward[layout.progressor, :, P + j, :] = r_j[j][:, None]
    rate = [m == layout.progressor for m in range(layout.n_modules)]
    optimistic = [m == layout.explorer for m in range(layout.n_modules)]
    expected = model_terms(model.p[0], model.d[0], reward, termination, gamma=config.gamma,
                           rate=rate, optimistic=optimistic, primitive=layout.primitive_mask())
    reference = policy_iteration(expected, layout.static_actions().unsqueeze(1),
                                 max_iterations=200)
    solved = solve_modules(model, layout, config, model.progress()[:, :k])
    torch.testing.assert_close(solved.q[0], reference.q, rtol=0, atol=1e-9)
    assert torch.equal(solved.policy[0], reference.policy)


def test_the_module_solver_checks_its_inputs():
    config = AgentConfig(k=4)
    agent = trained_agent(config, seed=1, episodes=2, task_episodes=0)
    progress = agent.model.progress()[:, : config.k]
    with pytest.raises(ValueError, match="progress has shape"):
        solve_modules(agent.model, agent.layout, config, progress[:, :2])
    with pytest.raises(ValueError, match="start_policy has shape"):
        solve_modules(agent.model, agent.layout, config, progress,
                      start_policy=agent.policy[:, :2])


def test_a_batch_of_models_solves_as_each_model_alone():
    config = AgentConfig(k=3, ex_skill_actions="primitives+explorer")
    agents = [trained_agent(config, seed=s, episodes=4 + s) for s in range(3)]
    layout = agents[0].layout
    batch = AugmentedMarkovModel(20, layout.n_actions, layout.n_tracked, config.model,
                                 batch_shape=(3,))
    batch.load_dense(**{name: torch.cat([a.model.dense(name) for a in agents])
                        for name in ("counts", "p", "d", "r", "z", "q", "dq")})
    start = torch.cat([a.policy for a in agents])
    together = solve_modules(batch, layout, config, batch.progress()[:, :3], start_policy=start)
    for i, agent in enumerate(agents):
        alone = solve_modules(agent.model, layout, config, agent.model.progress()[:, :3],
                              start_policy=agent.policy)
        assert torch.equal(together.q[i], alone.q[0])
        assert torch.equal(together.policy[i], alone.policy[0])
        assert torch.equal(together.iterations[i], alone.iterations[0])


def test_a_non_finite_model_is_an_error_not_a_silent_solution():
    config = AgentConfig(k=4)
    agent = trained_agent(config, seed=1, episodes=3, task_episodes=0)
    s, a, s_next = torch.nonzero(agent.model.p[0] > 0)[0].tolist()
    z = agent.model.z
    z[0, 0, s, a, s_next] = float("nan")  # a continuation term
    agent.model.load_dense(z=z)
    with pytest.raises(FloatingPointError, match="non-finite"):
        agent.solve()
    z[0, 0, s, a, s_next] = 0.0
    agent.model.load_dense(z=z)
    agent.solve()  # finite again
    r = agent.model.r
    r[0, 0, s, a, s_next] = float("inf")  # a reward term
    agent.model.load_dense(r=r)
    with pytest.raises(FloatingPointError, match="non-finite"):
        agent.solve()


def test_the_policy_evaluation_solve_agrees_with_lapack_on_sparse_systems():
    from tactile_rl.kernels.module_solver import _solve_system

    rng = np.random.default_rng(3)
    for _ in range(200):
        S = int(rng.integers(2, 30))
        T = rng.random((S, S)) * (rng.random((S, S)) < rng.uniform(0.05, 0.6))
        T *= rng.uniform(0.1, 0.95) / np.maximum(T.sum(1, keepdims=True), 1e-9)  # rows < 1
        system = np.zeros((S, S + 1))
        system[:, :S] = np.eye(S) - T
        system[:, S] = rng.random(S) * (rng.random(S) < 0.7)
        expected = np.linalg.solve(system[:, :S], system[:, S])
        x = np.empty(S)
        _solve_system(system.copy(), x)
        np.testing.assert_allclose(x, expected, rtol=1e-12, atol=1e-14)
