"""The exact tabular fast path of LSPI (docs/design.md#lspi-solvers).

With indicator features, LSPI's fixed point is policy evaluation on the model, which is
solved in state space: ``(I - M_pi) V = R_pi`` with ``M_pi(s, s') = T(s, pi(s), s')``, then
``Q(s, a) = R_sa(s, a) + sum_s' T(s, a, s') V(s')``, where

* ``R_sa(s, a) = sum_s' p(s'|s,a) scale(d) r(s, a, s')`` (Eq. 9) and
* ``T(s, a, s') = p(s'|s,a) gamma^d (1 - z(s, a, s'))`` (Eq. 8, the (1 - z) termination).

That is an |S| x |S| system per problem instead of |S||A| x |S||A|. The model is sparse (a
few successors per pair), so ``T`` is kept as a list of its non-zero entries and every step
costs O(entries) besides the dense solve. Any number of problems (modules x agents) are
solved together as one batch.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from tactile_rl.lspi.common import LspiResult, greedy, reward_scale, solve_linear

log = logging.getLogger(__name__)

DENSE_LIMIT = 2_000_000
"""Policy evaluation densifies ``T`` when it has at most this many entries (fewer, larger
kernels: faster at the finger's and the chain walk's sizes); larger problems stay sparse."""


@dataclass
class TabularTerms:
    """``R_sa`` and the continuation ``T`` of a batch of tabular problems.

    ``T`` is held dense (small problems: fewer, larger kernels) or as its list of non-zero
    entries (large sparse models); either converts to the other.

    Attributes:
        R_sa: ``[*batch, S, A]`` expected scaled one-step reward.
        T: ``[*batch, S, A, S]`` dense ``p gamma^d (1 - z)``, or None.
        index: ``[4, E]`` long, the entries of ``T``: (flat problem, s, a, s'), or None.
        continuation: ``[E]`` their values; duplicate entries add up.
    """

    R_sa: Tensor
    T: Tensor | None = None
    index: Tensor | None = None
    continuation: Tensor | None = None

    def __post_init__(self) -> None:
        if self.T is None and (self.index is None or self.continuation is None):
            raise ValueError("TabularTerms needs T, or index and continuation")

    @property
    def batch_shape(self) -> torch.Size:
        return self.R_sa.shape[:-2]

    @property
    def dense_size(self) -> int:
        S, A = self.R_sa.shape[-2:]
        return math.prod(self.batch_shape) * S * A * S

    def dense_T(self) -> Tensor:
        """``[*batch, S, A, S]``."""
        if self.T is not None:
            return self.T
        assert self.index is not None and self.continuation is not None
        S, A = self.R_sa.shape[-2:]
        T = torch.zeros(math.prod(self.batch_shape), S, A, S, dtype=self.continuation.dtype)
        T.index_put_(tuple(self.index), self.continuation, accumulate=True)
        return T.reshape(*self.batch_shape, S, A, S)

    def entries(self) -> tuple[Tensor, Tensor]:
        """``(index [4, E], continuation [E])``."""
        if self.index is not None and self.continuation is not None:
            return self.index, self.continuation
        assert self.T is not None
        flat = self.T.reshape(-1, *self.T.shape[-3:])
        index = torch.stack(torch.nonzero(flat, as_tuple=True))
        return index, flat[tuple(index)]


def policy_iteration(
    terms: TabularTerms,
    allowed: Tensor,
    start_policy: Tensor | None = None,
    max_iterations: int = 50,
) -> LspiResult:
    """Exact tabular LSPI for every problem of the batch.

    Args:
        terms: the problems (see :class:`TabularTerms`).
        allowed: bool, broadcastable to ``[*batch, S, A]``: each module's action set.
        start_policy: ``[*batch, S]`` (broadcastable) the previous policy; default greedy on
            ``R_sa``.
        max_iterations: cap on policy-iteration steps; hitting it is logged.
    """
    batch = terms.batch_shape
    S, A = terms.R_sa.shape[-2:]
    n = math.prod(batch)
    R = terms.R_sa.reshape(n, S, A)
    allowed_flat = torch.as_tensor(allowed, dtype=torch.bool).expand(*batch, S, A).reshape(n, S, A)
    if not allowed_flat.any(dim=-1).all():
        raise ValueError("every state needs at least one allowed action")
    if start_policy is None:
        policy = greedy(R, allowed_flat)
    else:
        policy = start_policy.expand(*batch, S).reshape(n, S).clone()
    small = terms.T is not None or terms.dense_size <= DENSE_LIMIT
    evaluate = _dense_evaluator(terms) if small else _sparse_evaluator(terms)
    iterations = torch.zeros(n, dtype=torch.long)
    converged = torch.zeros(n, dtype=torch.bool)
    q = R.clone()
    active = torch.arange(n)  # the problems whose policy still changes
    for _ in range(max_iterations):
        q_active = evaluate(policy[active], active)
        q[active] = q_active
        new_policy = greedy(q_active, allowed_flat[active], prefer=policy[active])
        iterations[active] += 1
        stable = (new_policy == policy[active]).all(dim=-1)
        converged[active[stable]] = True
        policy[active] = new_policy
        active = active[~stable]
        if active.numel() == 0:
            break
    if not converged.all():
        log.info("policy iteration hit its cap of %d steps in %d of %d problems",
                 max_iterations, int((~converged).sum()), n)
    return LspiResult(q=q.reshape(*batch, S, A), policy=policy.reshape(*batch, S),
                      iterations=iterations.reshape(batch), converged=converged.reshape(batch))


def _dense_evaluator(terms: TabularTerms) -> Callable[[Tensor, Tensor], Tensor]:
    """Policy evaluation with a dense ``T``: ``(policy [m, S], problems [m]) -> Q [m, S, A]``
    for the listed problems."""
    S, A = terms.R_sa.shape[-2:]
    R = terms.R_sa.reshape(-1, S, A)
    T = terms.dense_T().reshape(-1, S, A, S)
    T_rows = T.reshape(-1, S * A, S)  # for Q = R + T V as one batched product
    eye = torch.eye(S, dtype=R.dtype)
    states = torch.arange(S)

    def evaluate(policy: Tensor, problems: Tensor) -> Tensor:
        every = problems.numel() == R.shape[0]
        M_pi = T[problems[:, None], states[None, :], policy]  # [m, S, S]
        R_m = R if every else R[problems]
        R_pi = R_m.gather(-1, policy.unsqueeze(-1)).squeeze(-1)
        V = solve_linear(eye - M_pi, R_pi)  # [m, S]
        rows = T_rows if every else T_rows[problems]
        return R_m + torch.bmm(rows, V.unsqueeze(-1)).reshape(R_m.shape)

    return evaluate


def _sparse_evaluator(terms: TabularTerms) -> Callable[[Tensor, Tensor], Tensor]:
    """Policy evaluation from the entry list of ``T``: O(entries) besides the solve.

    Policy iteration lists fewer problems at every step (those still changing), so the entries
    of the last call's problems are narrowed, not the whole list searched again.
    """
    S, A = terms.R_sa.shape[-2:]
    R = terms.R_sa.reshape(-1, S, A)
    index, value = terms.entries()
    eye = torch.eye(S, dtype=R.dtype)
    # The entries of the problems of the last call: (global problem, s, a, s', value).
    current = [index[0], index[1], index[2], index[3], value]
    listed = [R.shape[0]]  # how many problems the last call listed

    def evaluate(policy: Tensor, problems: Tensor) -> Tensor:
        local = torch.full((R.shape[0],), -1, dtype=torch.long)
        local[problems] = torch.arange(problems.numel())
        if problems.numel() != listed[0]:  # a subset of the last call's problems
            keep = local[current[0]] >= 0
            current[:] = [part[keep] for part in current]
            listed[0] = problems.numel()
        global_problem, s, a, s_next, v = current
        problem = local[global_problem]
        chosen = a == policy[problem, s]  # the entries of M_pi
        M_pi = torch.zeros(problems.numel(), S, S, dtype=R.dtype)
        M_pi.index_put_((problem[chosen], s[chosen], s_next[chosen]), v[chosen],
                        accumulate=True)
        R_m = R[problems]
        R_pi = R_m.gather(-1, policy.unsqueeze(-1)).squeeze(-1)
        V = solve_linear(eye - M_pi, R_pi)  # [m, S]
        return R_m.index_put((problem, s, a), v * V[problem, s_next], accumulate=True)

    return evaluate


def model_terms(
    p: Tensor,
    d: Tensor,
    reward: Tensor,
    termination: Tensor,
    *,
    gamma: float,
    rate: Tensor | Sequence[bool] | bool = False,
    optimistic: Tensor | Sequence[bool] | bool = False,
    primitive: Tensor | None = None,
    dense: bool = False,
) -> TabularTerms:
    """The fast path's terms for M modules solved on one model (docs/design.md#lspi-solvers).

    Args:
        p, d: ``[*B, S, A, S]`` the model's probabilities and durations.
        reward, termination: broadcastable to ``[*B, M, S, A, S]``: each module's r and z
            (the explorer's exp(-c) and the progressor's per-action reward broadcast too;
            the sparse path never materialises that size).
        gamma: discount.
        rate: ``[M]`` bool: modules whose reward is paid per primitive step (progressor).
        optimistic: ``[M]`` bool: modules for which an untried primitive counts as a step to
            an unvisited state, reward 1 and termination 1 (the explorer).
        primitive: ``[A]`` bool, which actions are primitives (needed with ``optimistic``).
        dense: build ``T`` with dense products over ``[*B, M, S, A, S]`` instead of from the
            model's supported entries (the default, cheaper: the model is sparse).

    Returns:
        Terms with batch shape ``[*B, M]``.
    """
    model_batch = p.shape[:-3]
    S, A = p.shape[-3], p.shape[-2]
    if reward.dim() < 4 or termination.dim() < 4:
        raise ValueError("reward and termination need a module axis: [*B, M, S, A, S]")
    n_modules = torch.broadcast_shapes(reward.shape, termination.shape)[-4]
    full = (*model_batch, n_modules, S, A, S)
    rate_m = torch.as_tensor(rate, dtype=torch.bool).expand(n_modules)
    optimistic_m = torch.as_tensor(optimistic, dtype=torch.bool).expand(n_modules)
    if optimistic_m.any() and primitive is None:
        raise ValueError("optimistic modules need the primitive action mask")
    support = p > 0
    if dense:
        p_m, d_m = p.unsqueeze(-4), d.unsqueeze(-4)
        scale = reward_scale(d_m, gamma, rate_m.reshape(n_modules, 1, 1, 1))
        R_sa = (p_m * scale * reward).sum(dim=-1).expand(full[:-1])  # Eq. 9
        T = (p_m * gamma**d_m * (1.0 - termination)).expand(full)  # Eq. 8
        terms = TabularTerms(R_sa=R_sa, T=T)
    else:
        terms = _sparse_model_terms(p, d, reward.expand(full), termination.expand(full),
                                    support, gamma=gamma, rate=rate_m)
    if optimistic_m.any():
        assert primitive is not None
        untried = ~support.any(dim=-1) & primitive  # [*B, S, A]; rows with no entries
        boost = untried.unsqueeze(-3) & optimistic_m.reshape(n_modules, 1, 1)
        terms.R_sa = torch.where(boost, torch.ones_like(terms.R_sa), terms.R_sa)
    return terms


def _sparse_model_terms(p: Tensor, d: Tensor, reward: Tensor, termination: Tensor,
                        support: Tensor, *, gamma: float, rate: Tensor) -> TabularTerms:
    """:func:`model_terms` from the supported entries only (``reward``, ``termination``:
    broadcastable views of shape ``[*B, M, S, A, S]``; only their entries are read)."""
    model_batch = p.shape[:-3]
    n_modules, S, A = reward.shape[-4], p.shape[-3], p.shape[-2]
    n_model, n_pairs = math.prod(model_batch), S * A
    flat_shape = (n_model, n_pairs * S)
    b, flat = torch.nonzero(support.reshape(flat_shape), as_tuple=True)  # [E0] each
    p_e = p.reshape(flat_shape)[b, flat]
    d_e = d.reshape(flat_shape)[b, flat]
    r_e = reward.reshape(n_model, n_modules, -1)[b, :, flat]  # [E0, M]
    z_e = termination.reshape(n_model, n_modules, -1)[b, :, flat]
    scale = reward_scale(d_e.unsqueeze(-1), gamma, rate)  # [E0, M]
    pair, s_next = flat // S, flat % S  # pair = s * A + a
    problem = b.unsqueeze(-1) * n_modules + torch.arange(n_modules)  # [E0, M]
    R_sa = torch.zeros(n_model * n_modules * n_pairs, dtype=p.dtype)
    R_sa.index_add_(0, (problem * n_pairs + pair.unsqueeze(-1)).reshape(-1),
                    (p_e.unsqueeze(-1) * scale * r_e).reshape(-1))  # Eq. 9
    continuation = (p_e.unsqueeze(-1) * gamma ** d_e.unsqueeze(-1) * (1.0 - z_e)).reshape(-1)
    pair_rep = pair.unsqueeze(-1).expand(-1, n_modules).reshape(-1)
    index = torch.stack([problem.reshape(-1), pair_rep // A, pair_rep % A,
                         s_next.unsqueeze(-1).expand(-1, n_modules).reshape(-1)])
    return TabularTerms(R_sa=R_sa.reshape(*model_batch, n_modules, S, A), index=index,
                        continuation=continuation)


def solve_model(
    p: Tensor,
    d: Tensor,
    reward: Tensor,
    termination: Tensor,
    allowed: Tensor,
    *,
    gamma: float,
    rate: Tensor | Sequence[bool] | bool = False,
    optimistic: Tensor | Sequence[bool] | bool = False,
    primitive: Tensor | None = None,
    start_policy: Tensor | None = None,
    max_iterations: int = 50,
    dense: bool = False,
) -> LspiResult:
    """:func:`model_terms` then :func:`policy_iteration`: every module's Q on one model."""
    terms = model_terms(p, d, reward, termination, gamma=gamma, rate=rate,
                        optimistic=optimistic, primitive=primitive, dense=dense)
    return policy_iteration(terms, allowed, start_policy=start_policy,
                            max_iterations=max_iterations)
