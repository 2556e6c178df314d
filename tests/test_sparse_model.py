"""The compact model and its solver (docs/design.md#sparse-model, #sparse-solver): the same
episodes on the exact and the iterative evaluation give the same Q, which value iteration on
the generic terms confirms; the layout grows without losing an entry."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_agent_solve import generic_terms, trained_agent

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.agent.solve import solve_modules
from tactile_rl.config import ModelConfig
from tactile_rl.markov_model import AugmentedMarkovModel

EXACT, SWEEPS = 10**9, 0  # direct_states: always the LU solve, never


def value_iteration(terms, allowed, gamma, tol=1e-14):
    """Q* of every module by value iteration on the generic terms (``R_sa`` [M, S, A], T
    [M, S, A, S]), each module's best action over its allowed set."""
    R, T = terms.R_sa.numpy(), terms.dense_T().numpy()
    allowed = allowed.numpy()[:, None, :]  # [M, 1, A]
    q = R.copy()
    while True:
        v = np.where(allowed, q, -np.inf).max(axis=-1)  # [M, S]
        new = R + np.einsum("msat,mt->msa", T, v)
        if np.abs(new - q).max() < tol:
            return new
        q = new


def both_evaluations(agent, progress=None):
    """The agent's solve by the exact LU evaluation and by Gauss-Seidel, cold."""
    if progress is None:
        progress = agent.model.progress()[:, : agent.config.k]
    return [solve_modules(agent.model, agent.layout, agent.config, progress,
                          direct_states=limit) for limit in (EXACT, SWEEPS)]


def test_the_chain_walk_gives_the_same_q_by_either_evaluation_and_value_iteration():
    config = AgentConfig(k=4, ex_skill_actions="primitives+explorer+inskills")
    agent = trained_agent(config, seed=2, episodes=10)
    exact, sweeps = both_evaluations(agent)
    assert bool(exact.converged.all()) and bool(sweeps.converged.all())
    torch.testing.assert_close(sweeps.q, exact.q, rtol=0, atol=1e-9)
    truth = value_iteration(generic_terms(agent), agent.layout.static_actions(), config.gamma)
    np.testing.assert_allclose(exact.q[0].numpy(), truth, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sweeps.q[0].numpy(), truth, rtol=0, atol=1e-9)
    # Warm-started from the exact solution, Gauss-Seidel stays on it.
    warm = solve_modules(agent.model, agent.layout, agent.config,
                         agent.model.progress()[:, :4], start_policy=exact.policy,
                         start_q=exact.q, direct_states=SWEEPS)
    assert int(warm.iterations.max()) == 1
    torch.testing.assert_close(warm.q, exact.q, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_random_sparse_mdps_give_the_same_q_by_either_evaluation_and_value_iteration(seed):
    gen = torch.Generator().manual_seed(seed)
    S, P, k = 30, 3, 2
    config = AgentConfig(k=k, gamma=0.9, ex_skill_actions="primitives+explorer")
    agent = CuriousAgent(S, P, config, EqualDivision(k), n_ex_skills=1)
    model, A, M = agent.model, agent.layout.n_actions, agent.layout.n_tracked
    successors = torch.rand(S, A, S, generator=gen).argsort(-1)[..., :3]
    p = torch.zeros(S, A, S, dtype=torch.float64)
    p.scatter_(-1, successors, torch.rand(S, A, 3, generator=gen, dtype=torch.float64))
    p[torch.rand(S, A, generator=gen) < 0.3] = 0.0  # untried pairs: the explorer's optimism
    p = p / p.sum(-1, keepdim=True).clamp(min=1e-300)
    support = p > 0
    model.load_dense(
        p=p[None], counts=(support * torch.randint(1, 4, (S, A, S), generator=gen))[None].double(),
        d=torch.where(support, torch.randint(1, 6, (S, A, S), generator=gen), 0)[None].double(),
        r=(torch.rand(M, S, A, S, generator=gen, dtype=torch.float64) * support)[None],
        z=(torch.rand(M, S, A, S, generator=gen, dtype=torch.float64) * support * 0.5)[None],
        dq=(torch.rand(M, S, A, S, generator=gen, dtype=torch.float64) * support * 0.1)[None])
    assert int(model.entries()) == int(support.sum())
    exact, sweeps = both_evaluations(agent)
    torch.testing.assert_close(sweeps.q, exact.q, rtol=0, atol=1e-9)
    truth = value_iteration(generic_terms(agent), agent.layout.static_actions(), config.gamma)
    np.testing.assert_allclose(exact.q[0].numpy(), truth, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sweeps.q[0].numpy(), truth, rtol=0, atol=1e-9)


def test_rows_that_outgrow_their_room_and_pools_that_fill_keep_every_entry():
    # One row with many successors (it moves to the pool's end several times) among rows of
    # one: the counts must be the samples' histogram, and p a distribution on each row.
    S, A = 40, 3
    rng = np.random.default_rng(0)
    state = np.concatenate([np.zeros(60, dtype=np.int64), rng.integers(S, size=200)])
    action = np.concatenate([np.zeros(60, dtype=np.int64), rng.integers(A, size=200)])
    next_state = np.concatenate([rng.permutation(S)[:30].repeat(2), rng.integers(S, size=200)])
    n = len(state)
    model = AugmentedMarkovModel(S, A, 1, ModelConfig(w_o=0.0))
    model.update_episode({
        "state": torch.from_numpy(state), "action": torch.from_numpy(action),
        "next_state": torch.from_numpy(next_state), "duration": torch.ones(n, dtype=torch.float64),
        "reward": torch.zeros(n, 1, dtype=torch.float64),
        "termination": torch.zeros(n, 1, dtype=torch.float64)})
    histogram = np.zeros((S, A, S))
    np.add.at(histogram, (state, action, next_state), 1.0)
    np.testing.assert_array_equal(model.counts.numpy(), histogram)
    assert int(model.entries()) == int((histogram > 0).sum())
    assert model.successor.shape[1] > 64  # the first pool was repacked into a larger one
    sums = model.p.sum(-1)
    tried = histogram.sum(-1) > 0
    torch.testing.assert_close(sums[torch.from_numpy(tried)],
                               torch.ones(int(tried.sum()), dtype=torch.float64))
    assert torch.equal(model.p > 0, torch.from_numpy(histogram > 0))
    copy = AugmentedMarkovModel(S, A, 1, ModelConfig(w_o=0.0))
    copy.load_state_dict(model.state_dict())
    for name, value in model.state_dict().items():
        assert torch.equal(copy.state_dict()[name], value), name


def test_memory_grows_with_the_entries_not_with_the_states_squared():
    S, A = 20_000, 9  # dense, one quantity alone would be 28.8 GB
    model = AugmentedMarkovModel(S, A, 4, ModelConfig())
    n = 500
    rng = np.random.default_rng(1)
    state = rng.integers(S, size=n)
    model.update_episode({
        "state": torch.from_numpy(state), "action": torch.from_numpy(rng.integers(A, size=n)),
        "next_state": torch.from_numpy((state + 1) % S),
        "duration": torch.ones(n, dtype=torch.float64),
        "reward": torch.zeros(n, 4, dtype=torch.float64),
        "termination": torch.zeros(n, 4, dtype=torch.float64)})
    stored = model.successor.nbytes + model.values.nbytes + sum(a.nbytes for a in model.rows)
    assert stored < 10_000_000  # S * A row arrays and the entries
    assert model.arrivals().sum() == n and int(model.entries()) <= n
