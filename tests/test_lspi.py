"""LSPI against independent truth: value iteration, hand-solved MDPs, and solver agreement."""

from __future__ import annotations

import pytest
import torch

from tactile_rl.lspi import (
    lspi_from_samples,
    lspi_general,
    model_terms,
    policy_iteration,
    samples_from_model,
    tabular_features,
)


def random_model(generator, S, A, successors=3, durations=False, terminations=False,
                 untried=0.0):
    p = torch.zeros(S, A, S, dtype=torch.float64)
    for s in range(S):
        for a in range(A):
            if torch.rand((), generator=generator) < untried:
                continue
            nxt = torch.randperm(S, generator=generator)[:successors]
            p[s, a, nxt] = torch.rand(successors, generator=generator, dtype=torch.float64) + 0.1
    p = p / p.sum(-1, keepdim=True).clamp(min=1e-300)
    d = torch.where(p > 0, 1.0, 0.0).double()
    if durations:
        d = d * torch.randint(1, 6, (S, A, S), generator=generator)
    r = torch.rand(S, A, S, generator=generator, dtype=torch.float64) * (p > 0)
    z = torch.zeros_like(p)
    if terminations:
        z = torch.rand(S, A, S, generator=generator, dtype=torch.float64) * (p > 0)
    return p, d, r, z


def value_iteration(p, r, gamma, tol=1e-14):
    R_sa = (p * r).sum(-1)
    q = torch.zeros_like(R_sa)
    while True:
        new_q = R_sa + gamma * (p * q.max(-1).values).sum(-1)
        if (new_q - q).abs().max() < tol:
            return new_q
        q = new_q


def test_fast_path_and_general_lspi_equal_value_iteration():
    gen = torch.Generator().manual_seed(1)
    S, A, gamma = 8, 3, 0.95
    p, d, r, z = random_model(gen, S, A)
    q_star = value_iteration(p, r, gamma)
    terms = model_terms(p, d, r.unsqueeze(0), z.unsqueeze(0), gamma=gamma)
    allowed = torch.ones(S, A, dtype=torch.bool)
    fast = policy_iteration(terms, allowed)
    torch.testing.assert_close(fast.q[0], q_star, rtol=0, atol=1e-9)
    assert bool(fast.converged.all())
    general = lspi_general(tabular_features(S, A), gamma=gamma, allowed=allowed,
                           **samples_from_model(p, d, r, z))
    torch.testing.assert_close(general.q, q_star, rtol=0, atol=1e-9)
    assert torch.equal(general.policy, q_star.argmax(-1))


@pytest.mark.parametrize("seed", range(6))
def test_general_and_fast_solvers_agree_with_durations_terminations_and_masks(seed):
    gen = torch.Generator().manual_seed(100 + seed)
    S, A, gamma = 7, 5, 0.9
    p, d, r, z = random_model(gen, S, A, durations=True, terminations=True, untried=0.25)
    primitive = torch.tensor([True, True, True, False, False])
    allowed = torch.rand(S, A, generator=gen) < 0.7
    allowed[:, 0] = True
    rate = bool(seed % 2)
    optimistic = seed % 3 == 0
    terms = model_terms(p, d, r.unsqueeze(0), z.unsqueeze(0), gamma=gamma,
                        rate=torch.tensor([rate]), optimistic=torch.tensor([optimistic]),
                        primitive=primitive)
    fast = policy_iteration(terms, allowed)
    general = lspi_general(tabular_features(S, A), gamma=gamma, allowed=allowed, rate=rate,
                           **samples_from_model(p, d, r, z, optimistic=optimistic,
                                                primitive=primitive))
    torch.testing.assert_close(general.q, fast.q[0], rtol=0, atol=1e-9)
    if optimistic:  # every untried primitive is worth exactly 1
        untried = (p == 0).all(-1) & primitive
        assert torch.all(fast.q[0][untried] == 1.0)


def test_fast_path_is_batched_over_modules_and_agents():
    gen = torch.Generator().manual_seed(7)
    S, A, gamma = 6, 4, 0.95
    models = [random_model(gen, S, A, durations=True, terminations=True) for _ in range(4)]
    p = torch.stack([m[0] for m in models]).reshape(2, 2, S, A, S)[:, 0]  # [agents=2, ...]
    d = torch.stack([m[1] for m in models]).reshape(2, 2, S, A, S)[:, 0]
    r = torch.stack([m[2] for m in models]).reshape(2, 2, S, A, S)  # [agents, modules, ...]
    z = torch.stack([m[3] for m in models]).reshape(2, 2, S, A, S)
    allowed = torch.ones(S, A, dtype=torch.bool)
    batched = policy_iteration(model_terms(p, d, r, z, gamma=gamma), allowed)
    for agent in range(2):
        for module in range(2):
            one = policy_iteration(model_terms(p[agent], d[agent], r[agent, module][None],
                                               z[agent, module][None], gamma=gamma), allowed)
            torch.testing.assert_close(batched.q[agent, module], one.q[0], rtol=0, atol=1e-12)


def test_three_state_chain_with_a_terminal_state_by_hand():
    # 0 -> 1 -> 2 (terminal, reward 1 on entering); action 1 in 0 jumps to 2 with reward 0.5.
    gamma = 0.9
    q = lspi_from_samples(
        states=[0, 1, 0], actions=[0, 0, 1], rewards=[0.0, 1.0, 0.5], next_states=[1, 2, 2],
        n_states=3, n_actions=2, gamma=gamma, absorbing=[False, True, True])
    expected = torch.tensor([[gamma * 1.0, 0.5], [1.0, 0.0], [0.0, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(q, expected, rtol=0, atol=1e-12)


def test_samples_count_once_and_durations_discount():
    # (0,0) is seen twice: once to 1 (worth 1 there) and once to 0; d = 2 discounts gamma^2.
    gamma = 0.5
    q = lspi_from_samples([0, 0, 1], [0, 0, 0], [0.0, 0.0, 1.0], [1, 2, 2], n_states=3,
                          n_actions=1, gamma=gamma, durations=[2, 1, 1], terminations=[0, 0, 1])
    # Q(1) = 1; Q(0) = 0.5 (gamma^2 Q(1)) + 0.5 (gamma Q(2) = 0).
    torch.testing.assert_close(q[:, 0], torch.tensor([0.5 * 0.25, 1.0, 0.0],
                                                     dtype=torch.float64))


def test_empty_model_gives_zero_and_singular_a_is_finite():
    q = lspi_from_samples([], [], [], [], n_states=4, n_actions=2, gamma=0.95)
    assert torch.equal(q, torch.zeros(4, 2, dtype=torch.float64))
    # gamma = 1 with a self-loop that never terminates: A = 1 - 1 = 0 is singular.
    q = lspi_from_samples([0, 0], [0, 1], [0.0, 1.0], [0, 1], n_states=2, n_actions=2,
                          gamma=1.0, absorbing=[False, True])
    assert torch.isfinite(q).all()
    assert q[0, 1] == 1.0
    general = lspi_general(tabular_features(2, 1), torch.tensor([0]), torch.tensor([0]),
                           torch.tensor([0]), torch.ones(1), torch.zeros(1), torch.ones(1),
                           torch.zeros(1), gamma=1.0, allowed=torch.ones(2, 1, dtype=torch.bool))
    assert torch.isfinite(general.q).all() and bool(general.converged)


def test_policy_iteration_starts_from_a_given_policy_and_stops():
    gen = torch.Generator().manual_seed(3)
    p, d, r, z = random_model(gen, 10, 3)
    terms = model_terms(p, d, r[None], z[None], gamma=0.95)
    allowed = torch.ones(10, 3, dtype=torch.bool)
    cold = policy_iteration(terms, allowed)
    warm = policy_iteration(terms, allowed, start_policy=cold.policy)
    assert int(warm.iterations) == 1 and torch.equal(warm.policy, cold.policy)
    capped = policy_iteration(terms, allowed, start_policy=torch.zeros(1, 10, dtype=torch.long),
                              max_iterations=1)
    assert int(capped.iterations) == 1 and not bool(capped.converged)


def test_terms_match_the_definition():
    gen = torch.Generator().manual_seed(9)
    S, A, gamma = 5, 3, 0.9
    p, d, r, z = random_model(gen, S, A, durations=True, terminations=True, untried=0.2)
    terms = model_terms(p, d, r[None], z[None], gamma=gamma, rate=[True])
    T = p * gamma**d * (1 - z)
    scale = (1 - gamma**d) / (1 - gamma)
    torch.testing.assert_close(terms.dense_T()[0], T, rtol=0, atol=1e-15)
    torch.testing.assert_close(terms.R_sa[0], (p * scale * r).sum(-1), rtol=0, atol=1e-15)


def test_exact_and_iterative_evaluation_agree_on_batched_modules():
    gen = torch.Generator().manual_seed(12)
    S, A, M, gamma = 9, 6, 4, 0.95
    p, d, _, _ = random_model(gen, S, A, durations=True, untried=0.2)
    r = torch.rand(M, S, A, S, generator=gen, dtype=torch.float64) - 0.3
    z = torch.rand(M, S, A, S, generator=gen, dtype=torch.float64)
    allowed = torch.rand(M, S, A, generator=gen) < 0.6
    allowed[..., 0] = True
    kwargs = dict(gamma=gamma, rate=[False, False, True, False],
                  optimistic=[False, True, False, False], primitive=torch.arange(A) < 4)
    terms = model_terms(p, d, r, z, **kwargs)
    exact = policy_iteration(terms, allowed, direct_states=S)  # the LU solve
    sweeps = policy_iteration(terms, allowed, direct_states=0)  # Gauss-Seidel
    torch.testing.assert_close(exact.q, sweeps.q, rtol=0, atol=1e-9)
    assert torch.equal(exact.policy, sweeps.policy)


def test_bad_sample_arrays_are_named():
    with pytest.raises(ValueError, match="next_states"):
        lspi_from_samples([0], [0], [1.0], [5], n_states=2, n_actions=1, gamma=0.9)
    with pytest.raises(ValueError, match="actions has 2 entries"):
        lspi_from_samples([0], [0, 1], [1.0], [1], n_states=2, n_actions=2, gamma=0.9)
    with pytest.raises(ValueError, match="gamma"):
        lspi_from_samples([0], [0], [1.0], [1], n_states=2, n_actions=1, gamma=1.5)


def test_both_solvers_take_the_optimism_from_one_rule():
    # Three states, two primitives and one call: (1, 0) and (2, 1) untried primitives, (2, 2)
    # an untried call (no optimism). By hand: an untried primitive is worth exactly 1.
    p = torch.zeros(3, 3, 3, dtype=torch.float64)
    p[0, :, 1] = 1.0
    p[1, 1, 2] = p[1, 2, 0] = 1.0
    p[2, 0, 0] = 1.0
    d = (p > 0).double()
    zero = torch.zeros_like(p)
    primitive = torch.tensor([True, True, False])
    samples = samples_from_model(p, d, zero, zero, optimistic=True, primitive=primitive)
    extra = samples["weights"].shape[0] - int((p > 0).sum())
    assert extra == 2 and samples["states"][-2:].tolist() == [1, 2]
    assert samples["actions"][-2:].tolist() == [0, 1]
    allowed = torch.ones(3, 3, dtype=torch.bool)
    general = lspi_general(tabular_features(3, 3), gamma=0.5, allowed=allowed, **samples)
    fast = policy_iteration(model_terms(p, d, zero[None], zero[None], gamma=0.5,
                                        optimistic=True, primitive=primitive), allowed)
    torch.testing.assert_close(general.q, fast.q[0], rtol=0, atol=1e-12)
    assert general.q[1, 0] == 1.0 and general.q[2, 1] == 1.0 and general.q[2, 2] == 0.0
    with pytest.raises(ValueError, match="first actions"):
        samples_from_model(p, d, zero, zero, optimistic=True,
                           primitive=torch.tensor([True, False, True]))
