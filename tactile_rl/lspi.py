"""Least-squares policy iteration on the augmented Markov model (Eqs. 4-9, DESIGN 2.4).

Two solvers give one answer:

* :func:`lspi_general` is LSPI with any feature map phi: it builds A and b of Eqs. 8-9 from
  weighted samples, solves ``w = A^-1 b`` (Eq. 5; a least-squares fallback when A is
  singular) and improves the policy until it is stable.
* :func:`policy_iteration` is the exact tabular fast path: with indicator features LSPI's fixed
  point is policy evaluation on the model, solved in state space,
  ``(I - M_pi) V = R_pi`` and ``Q = R_sa + T V``. It is batched over any leading dimensions
  (modules, agents).

:func:`model_terms` turns the model's p, d, r, z into the fast path's ``R_sa`` and ``T``;
:func:`lspi_from_samples` is the public entry point on plain arrays of transitions.

State-action pairs with no sample have Q = 0 and are left out of the solve: in the fast path
their rows of ``R_sa`` and ``T`` are zero; in the general solver features that no sample
activates are dropped and the value of an unsampled successor pair is 0.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

log = logging.getLogger(__name__)

TIE_TOLERANCE = 1e-10
"""Q-values closer than this count as equal; the current policy's action is then kept."""


@dataclass
class LspiResult:
    """What a solve returns.

    Attributes:
        q: ``[..., S, A]`` Q-values.
        policy: ``[..., S]`` greedy actions over the allowed set.
        iterations: ``[...]`` policy-iteration steps each problem needed.
        converged: ``[...]`` whether its policy became stable before the cap.
    """

    q: Tensor
    policy: Tensor
    iterations: Tensor
    converged: Tensor


def reward_scale(duration: Tensor, gamma: float, rate: bool | Tensor) -> Tensor:
    """How a reward observed on a transition of ``duration`` steps enters b.

    ``gamma^(d-1)`` (Eq. 9: paid once at the end of the call), or, for a reward that is a
    rate paid on every primitive step of the call (the progressor's),
    ``sum_{t<d} gamma^t = (1 - gamma^d) / (1 - gamma)``.
    """
    once = gamma ** (duration - 1.0)
    if gamma == 1.0:
        per_step = duration.clone()
    else:
        per_step = (1.0 - gamma**duration) / (1.0 - gamma)
    rate = torch.as_tensor(rate, dtype=torch.bool)
    return torch.where(rate, per_step, once)


def greedy(q: Tensor, allowed: Tensor, prefer: Tensor | None = None) -> Tensor:
    """argmax of ``q [..., S, A]`` over ``allowed`` (broadcastable bool), keeping ``prefer``
    ``[..., S]`` where it is within :data:`TIE_TOLERANCE` of the maximum; otherwise the lowest
    maximising index."""
    masked = q.masked_fill(~allowed, float("-inf"))
    best = masked.argmax(dim=-1)
    if prefer is None:
        return best
    best_value = masked.gather(-1, best.unsqueeze(-1)).squeeze(-1)
    prefer_value = masked.gather(-1, prefer.unsqueeze(-1)).squeeze(-1)
    keep = prefer_value >= best_value - TIE_TOLERANCE
    return torch.where(keep, prefer, best)


def _solve(lhs: Tensor, rhs: Tensor) -> Tensor:
    """Batched ``lhs x = rhs`` (rhs ``[..., n]``) with a least-squares fallback."""
    solution, info = torch.linalg.solve_ex(lhs, rhs.unsqueeze(-1))
    solution = solution.squeeze(-1)
    bad = info != 0
    if bad.any():
        fallback = torch.linalg.lstsq(lhs[bad], rhs[bad].unsqueeze(-1), driver="gelsd")
        solution[bad] = fallback.solution.squeeze(-1)
    if not torch.isfinite(solution).all():  # an ill-conditioned lhs that LU did not flag
        broken = ~torch.isfinite(solution).all(dim=-1)
        fallback = torch.linalg.lstsq(lhs[broken], rhs[broken].unsqueeze(-1), driver="gelsd")
        solution[broken] = fallback.solution.squeeze(-1)
    return solution


def policy_iteration(
    R_sa: Tensor,
    T: Tensor,
    allowed: Tensor,
    start_policy: Tensor | None = None,
    max_iterations: int = 50,
) -> LspiResult:
    """Exact tabular LSPI: policy evaluation in state space, batched over leading dims.

    Args:
        R_sa: ``[..., S, A]`` expected scaled reward of one step of (s, a).
        T: ``[..., S, A, S]`` discounted continuation ``p(s'|s,a) gamma^d (1 - z)``.
        allowed: bool, broadcastable to ``[..., S, A]``: the module's action set.
        start_policy: ``[..., S]`` the previous policy (default: greedy on ``R_sa``).
        max_iterations: cap on policy-iteration steps.
    """
    batch = R_sa.shape[:-2]
    n_states = R_sa.shape[-2]
    allowed = torch.as_tensor(allowed, dtype=torch.bool).expand(R_sa.shape)
    if not allowed.any(dim=-1).all():
        raise ValueError("every state needs at least one allowed action")
    policy = greedy(R_sa, allowed) if start_policy is None else start_policy.expand(
        (*batch, n_states)).clone()
    eye = torch.eye(n_states, dtype=R_sa.dtype)
    iterations = torch.zeros(batch, dtype=torch.long)
    converged = torch.zeros(batch, dtype=torch.bool)
    q = torch.zeros_like(R_sa)
    for _ in range(max_iterations):
        index = policy.unsqueeze(-1)
        R_pi = R_sa.gather(-1, index).squeeze(-1)  # [..., S]
        M_pi = T.gather(-2, index.unsqueeze(-1).expand(*batch, n_states, 1, n_states))
        V = _solve(eye - M_pi.squeeze(-2), R_pi)  # [..., S]
        q = R_sa + (T * V[..., None, None, :]).sum(dim=-1)
        new_policy = greedy(q, allowed, prefer=policy)
        iterations += (~converged).long()
        stable = (new_policy == policy).all(dim=-1)
        converged |= stable
        policy = new_policy
        if converged.all():
            break
    if not converged.all():
        log.info("policy iteration hit its cap of %d steps in %d of %d problems",
                 max_iterations, int((~converged).sum()), converged.numel())
    return LspiResult(q=q, policy=policy, iterations=iterations, converged=converged)


def model_terms(
    p: Tensor,
    d: Tensor,
    reward: Tensor,
    termination: Tensor,
    *,
    gamma: float,
    rate: Tensor | bool = False,
    optimistic: Tensor | bool = False,
    primitive: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """The fast path's ``R_sa`` and ``T`` for modules solved on one model (DESIGN 2.4).

    Args:
        p, d: ``[*B, S, A, S]`` the model's probabilities and durations.
        reward, termination: ``[*B, M, S, A, S]`` each module's r and z (broadcastable).
        gamma: discount.
        rate: ``[M]`` bool, modules whose reward is paid per primitive step (progressor).
        optimistic: ``[M]`` bool, modules for which an untried primitive counts as a step to
            an unvisited state: reward 1 and termination 1 (the explorer).
        primitive: ``[A]`` bool, which actions are primitives (needed with ``optimistic``).

    Returns:
        ``R_sa [*B, M, S, A]`` and ``T [*B, M, S, A, S]``.
    """
    p = p.unsqueeze(-4)
    d = d.unsqueeze(-4)
    rate_m = torch.as_tensor(rate, dtype=torch.bool)
    scale = reward_scale(d, gamma, rate_m.reshape(*rate_m.shape, 1, 1, 1))
    R_sa = (p * scale * reward).sum(dim=-1)  # Eq. 9
    T = p * gamma**d * (1.0 - termination)  # Eq. 8
    optimistic_m = torch.as_tensor(optimistic, dtype=torch.bool)
    if optimistic_m.any():
        if primitive is None:
            raise ValueError("optimistic modules need the primitive action mask")
        untried = (p.squeeze(-4) == 0).all(dim=-1) & primitive  # [*B, S, A]
        boost = untried.unsqueeze(-3) & optimistic_m.reshape(*optimistic_m.shape, 1, 1)
        R_sa = torch.where(boost, torch.ones_like(R_sa), R_sa)
        T = T.masked_fill(boost.unsqueeze(-1), 0.0)
    return R_sa, T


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
        next_phi = features[next_states, next_actions] * sampled_pair[next_states, next_actions, None]
        A = weight_phi.T @ (phi - discount[:, None] * next_phi)  # Eq. 8
        omega = torch.zeros_like(omega)
        omega[active] = _solve(A[active][:, active], b[active])  # Eq. 5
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


def _as_tensor(values: Sequence[float] | np.ndarray | Tensor, dtype: torch.dtype,
               name: str, n: int | None) -> Tensor:
    tensor = torch.as_tensor(np.asarray(values) if not isinstance(values, Tensor) else values)
    if tensor.dim() != 1:
        raise ValueError(f"{name} must be 1-D, got shape {tuple(tensor.shape)}")
    if n is not None and tensor.shape[0] != n:
        raise ValueError(f"{name} has {tensor.shape[0]} entries, states has {n}")
    return tensor.to(dtype)


def lspi_from_samples(
    states: Sequence[int] | np.ndarray | Tensor,
    actions: Sequence[int] | np.ndarray | Tensor,
    rewards: Sequence[float] | np.ndarray | Tensor,
    next_states: Sequence[int] | np.ndarray | Tensor,
    *,
    n_states: int,
    n_actions: int,
    gamma: float,
    durations: Sequence[float] | np.ndarray | Tensor | None = None,
    terminations: Sequence[float] | np.ndarray | Tensor | None = None,
    absorbing: Sequence[bool] | np.ndarray | Tensor | None = None,
    max_iterations: int = 100,
) -> Tensor:
    """LSPI with tabular features on plain arrays of transitions (model-free form).

    Each sample counts once. ``durations`` (default 1) discount as in Eqs. 8-9; samples with
    ``terminations`` (a probability in [0, 1]) or ``absorbing`` set do not bootstrap.

    Returns:
        Q of shape ``[n_states, n_actions]``, 0 for state-action pairs with no sample.

    Examples:
        >>> q = lspi_from_samples([0, 1], [0, 0], [0.0, 1.0], [1, 1], n_states=2,
        ...     n_actions=1, gamma=0.5, absorbing=[False, True])
        >>> q.squeeze(-1).tolist()
        [0.5, 1.0]
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
    s = _as_tensor(states, torch.long, "states", None)
    n = s.shape[0]
    a = _as_tensor(actions, torch.long, "actions", n)
    r = _as_tensor(rewards, torch.float64, "rewards", n)
    s2 = _as_tensor(next_states, torch.long, "next_states", n)
    dur = (torch.ones(n, dtype=torch.float64) if durations is None
           else _as_tensor(durations, torch.float64, "durations", n))
    term = (torch.zeros(n, dtype=torch.float64) if terminations is None
            else _as_tensor(terminations, torch.float64, "terminations", n))
    if absorbing is not None:
        term = torch.where(_as_tensor(absorbing, torch.bool, "absorbing", n), 1.0, term)
    for name, index, bound in (("states", s, n_states), ("next_states", s2, n_states),
                               ("actions", a, n_actions)):
        if n and (index.min() < 0 or index.max() >= bound):
            raise ValueError(f"{name} must lie in [0, {bound})")
    if n and (dur.min() < 1):
        raise ValueError("durations must be >= 1")
    # Tabular LSTDQ equals policy evaluation on the empirical model: accumulate by index.
    pair = s * n_actions + a
    n_pairs = n_states * n_actions
    visits = torch.zeros(n_pairs, dtype=torch.float64).index_add_(0, pair, torch.ones(n, dtype=torch.float64))
    reward_sum = torch.zeros(n_pairs, dtype=torch.float64).index_add_(
        0, pair, reward_scale(dur, gamma, False) * r)
    continuation = torch.zeros(n_pairs * n_states, dtype=torch.float64).index_add_(
        0, pair * n_states + s2, gamma**dur * (1.0 - term))
    per_visit = 1.0 / visits.clamp(min=1.0)
    R_sa = (reward_sum * per_visit).reshape(n_states, n_actions)
    T = (continuation.reshape(n_pairs, n_states) * per_visit[:, None]).reshape(
        n_states, n_actions, n_states)
    allowed = torch.ones(n_states, n_actions, dtype=torch.bool)
    return policy_iteration(R_sa, T, allowed, max_iterations=max_iterations).q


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
    and termination z; with ``optimistic``, every untried primitive (s, a) gives one of weight
    1, reward 1 and termination 1 (DESIGN 2.4).

    Args:
        p, d, reward, termination: ``[S, A, S]``.
    """
    s, a, s2 = torch.nonzero(p > 0, as_tuple=True)
    samples = {
        "states": s, "actions": a, "next_states": s2, "weights": p[s, a, s2],
        "rewards": reward[s, a, s2], "durations": d[s, a, s2],
        "terminations": termination[s, a, s2],
    }
    if optimistic:
        if primitive is None:
            raise ValueError("optimistic samples need the primitive action mask")
        us, ua = torch.nonzero((p == 0).all(dim=-1) & primitive, as_tuple=True)
        ones = torch.ones(us.shape[0], dtype=torch.float64)
        extra = {"states": us, "actions": ua, "next_states": us, "weights": ones,
                 "rewards": ones, "durations": ones, "terminations": ones}
        samples = {key: torch.cat([samples[key], extra[key].to(samples[key].dtype)])
                   for key in samples}
    return samples
