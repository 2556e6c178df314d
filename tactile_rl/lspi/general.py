"""LSPI with any feature map (Eqs. 4-9), and the model's sample set D for it."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from tactile_rl.kernels import module_solver
from tactile_rl.lspi.common import (
    LspiResult,
    greedy,
    leading_primitives,
    reward_scale,
    solve_linear,
)


def lspi_general(
    features: Tensor,
    states: Tensor,
    actions: Tensor,
    next_states: Tensor,
    weights: Tensor,
    rewards: Tensor,
    durations: Tensor,
    terminations: Tensor,
    *,
    gamma: float,
    allowed: Tensor,
    rate: bool = False,
    start_policy: Tensor | None = None,
    max_iterations: int = 50,
) -> LspiResult:
    """LSPI with any feature map (Eqs. 4-9).

    Args:
        features: ``[S, A, K]`` phi(s, a).
        states, actions, next_states: ``[N]`` long, the samples.
        weights: ``[N]`` sample weights (p(s'|s,a) for model samples, 1 for observed ones).
        rewards, durations, terminations: ``[N]``.
        gamma: discount.
        allowed: bool broadcastable to ``[S, A]``.
        rate: the reward is paid per primitive step of the sample's duration.
        start_policy: ``[S]`` initial policy (default: the lowest allowed action).
        max_iterations: cap on policy-iteration steps.
    """
    features = features.to(torch.float64)
    n_states, n_actions, _ = features.shape
    allowed = torch.as_tensor(allowed, dtype=torch.bool).expand(n_states, n_actions)
    phi = features[states, actions]  # [N, K]
    weights = weights.to(torch.float64)
    sampled_pair = torch.zeros(n_states, n_actions, dtype=torch.bool)
    sampled_pair[states, actions] = weights > 0
    active = (weights[:, None] * phi.square()).sum(dim=0) > 0  # features some sample uses
    discount = gamma ** durations.to(torch.float64) * (1.0 - terminations.double())
    b = (weights * reward_scale(durations.double(), gamma, rate) * rewards.double()) @ phi  # Eq. 9
    policy = (greedy(torch.zeros(n_states, n_actions, dtype=torch.float64), allowed)
              if start_policy is None else start_policy.clone())
    weight_phi = weights[:, None] * phi
    omega = torch.zeros(features.shape[-1], dtype=torch.float64)
    iterations, converged = 0, False
    for _ in range(max_iterations):
        next_actions = policy[next_states]
        # phi(s', pi(s')), with Q = 0 for a successor pair that no sample covers.
        next_phi = features[next_states, next_actions]
        next_phi = next_phi * sampled_pair[next_states, next_actions, None]
        A = weight_phi.T @ (phi - discount[:, None] * next_phi)  # Eq. 8
        omega = torch.zeros_like(omega)
        omega[active] = solve_linear(A[active][:, active], b[active])  # Eq. 5
        q = features @ omega  # Eq. 4
        new_policy = greedy(q, allowed, prefer=policy)
        iterations += 1
        if torch.equal(new_policy, policy):
            converged = True
            break
        policy = new_policy
    q = features @ omega
    return LspiResult(q=q, policy=policy, iterations=torch.tensor(iterations),
                      converged=torch.tensor(converged))


def tabular_features(n_states: int, n_actions: int) -> Tensor:
    """The paper's indicator features: phi(s, a) = e_{s * |A| + a}, shape ``[S, A, S*A]``."""
    return torch.eye(n_states * n_actions, dtype=torch.float64).reshape(
        n_states, n_actions, n_states * n_actions)


def samples_from_model(
    p: Tensor,
    d: Tensor,
    reward: Tensor,
    termination: Tensor,
    *,
    optimistic: bool = False,
    primitive: Tensor | None = None,
) -> dict[str, Tensor]:
    """The weighted sample set D of section 2.1.2 for one module, for :func:`lspi_general`.

    Every supported (s, a, s') gives a sample of weight p(s'|s,a) with reward r, duration d
    and termination z; with ``optimistic``, every untried primitive (s, a) gives the
    optimism's pseudo-sample, as the tabular solver's terms have it
    (:data:`tactile_rl.kernels.module_solver.OPTIMISTIC_REWARD`,
    docs/design.md#explorer-optimism).

    Args:
        p, d, reward, termination: ``[S, A, S]``.
        primitive: ``[A]`` bool, the primitives (the first actions), with ``optimistic``.
    """
    s, a, s2 = torch.nonzero(p > 0, as_tuple=True)
    samples = {
        "states": s, "actions": a, "next_states": s2, "weights": p[s, a, s2],
        "rewards": reward[s, a, s2], "durations": d[s, a, s2],
        "terminations": termination[s, a, s2],
    }
    if optimistic:
        extra = optimistic_samples(p, leading_primitives(primitive, p.shape[1]))
        samples = {key: torch.cat([samples[key], extra[key].to(samples[key].dtype)])
                   for key in samples}
    return samples


def optimistic_samples(p: Tensor, n_primitives: int) -> dict[str, Tensor]:
    """The optimism's pseudo-samples (:data:`tactile_rl.kernels.module_solver.OPTIMISTIC_REWARD`)
    of the untried primitives of ``p`` ``[S, A, S]``
    (:func:`tactile_rl.kernels.module_solver.untried_primitive`): weight 1, duration 1, that
    reward, termination 1 (the successor, never bootstrapped from, is s itself)."""
    untried = np.zeros(p.shape[:2], dtype=np.bool_)
    module_solver.untried_primitives((p > 0).sum(dim=-1).numpy().astype(np.int64),
                                     n_primitives, untried)
    us, ua = torch.nonzero(torch.from_numpy(untried), as_tuple=True)
    ones = torch.ones(us.shape[0], dtype=torch.float64)
    return {"states": us, "actions": ua, "next_states": us, "weights": ones,
            "rewards": ones * module_solver.OPTIMISTIC_REWARD, "durations": ones,
            "terminations": ones}
