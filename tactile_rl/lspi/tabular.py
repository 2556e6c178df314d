"""The tabular fast path of LSPI on plain tensors (docs/design.md#lspi-solvers).

With indicator features, LSPI's fixed point is policy evaluation on the model, which is
solved in state space: ``(I - M_pi) V = R_pi`` with ``M_pi(s, s') = T(s, pi(s), s')``, then
``Q(s, a) = R_sa(s, a) + sum_s' T(s, a, s') V(s')``, where

* ``R_sa(s, a) = sum_s' p(s'|s,a) scale(d) r(s, a, s')`` (Eq. 9) and
* ``T(s, a, s') = p(s'|s,a) gamma^d (1 - z(s, a, s'))`` (Eq. 8, the (1 - z) termination).

That is an |S| x |S| system per problem instead of |S||A| x |S||A|. These functions are the
agent's own compiled solver (:mod:`tactile_rl.kernels.module_solver`) on tensors:
:func:`model_terms` builds the terms with the agent's terms kernel on a model of the given
arrays, and :func:`policy_iteration` runs the agent's policy iteration (the exact LU solve up
to ``DIRECT_STATES`` states, Gauss-Seidel above, docs/design.md#sparse-solver) on any terms,
those of :func:`lspi_from_samples` included.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from tactile_rl.kernels import module_solver
from tactile_rl.lspi.common import IMPROVEMENT_TIE_TOLERANCE, LspiResult, leading_primitives
from tactile_rl.markov_model import AugmentedMarkovModel

log = logging.getLogger(__name__)


@dataclass
class TabularTerms:
    """``R_sa`` and the continuation ``T`` of a batch of tabular problems, ``T`` as the list
    of its non-zero entries.

    Attributes:
        R_sa: ``[*batch, S, A]`` expected scaled one-step reward.
        index: ``[4, E]`` long, the entries of ``T``: (flat problem, s, a, s').
        continuation: ``[E]`` their values; duplicate entries add up.
    """

    R_sa: Tensor
    index: Tensor
    continuation: Tensor

    @property
    def batch_shape(self) -> torch.Size:
        return self.R_sa.shape[:-2]

    def dense_T(self) -> Tensor:
        """``[*batch, S, A, S]``."""
        S, A = self.R_sa.shape[-2:]
        T = torch.zeros(math.prod(self.batch_shape), S, A, S, dtype=self.continuation.dtype)
        T.index_put_(tuple(self.index), self.continuation, accumulate=True)
        return T.reshape(*self.batch_shape, S, A, S)

    def entries(self) -> tuple[Tensor, Tensor]:
        """``(index [4, E], continuation [E])``."""
        return self.index, self.continuation


def policy_iteration(
    terms: TabularTerms,
    allowed: Tensor,
    start_policy: Tensor | None = None,
    max_iterations: int = 50,
    direct_states: int | None = None,
) -> LspiResult:
    """Tabular LSPI (policy iteration) for every problem of the batch, by the agent's
    compiled policy iteration.

    Args:
        terms: the problems (see :class:`TabularTerms`).
        allowed: bool, broadcastable to ``[*batch, S, A]``: each module's action set.
        start_policy: ``[*batch, S]`` (broadcastable) the previous policy; default greedy on
            ``R_sa``.
        max_iterations: cap on policy-iteration steps; hitting it is logged.
        direct_states: the largest |S| evaluated by the exact LU solve (default
            :data:`tactile_rl.kernels.module_solver.DIRECT_STATES`); above, Gauss-Seidel.
            A problem whose T may not contract (a row of T sums to 1 or more, gamma = 1)
            is always solved exactly.
    """
    batch = terms.batch_shape
    S, A = terms.R_sa.shape[-2:]
    n, SA = math.prod(batch), S * A
    R = np.ascontiguousarray(terms.R_sa.detach().reshape(n, SA).numpy(), dtype=np.float64)
    allowed_flat = np.ascontiguousarray(torch.as_tensor(allowed, dtype=torch.bool).expand(
        *batch, S, A).reshape(n, S, A).numpy())
    if not allowed_flat.any(axis=-1).all():
        raise ValueError("every state needs at least one allowed action")
    index, value = (part.detach() for part in terms.entries())
    problem, s, a, s_next = (index[i].numpy().astype(np.int64) for i in range(4))
    # The entries as rows (problem, s, a) in order, each row's in s' order, duplicates added.
    full = ((problem * S + s) * A + a) * S + s_next
    cells, inverse = np.unique(full, return_inverse=True)
    continuation = np.zeros(len(cells))
    np.add.at(continuation, inverse, value.numpy().astype(np.float64))
    rows = cells // S
    offsets = np.zeros(n * SA + 1, dtype=np.int64)
    offsets[1:] = np.cumsum(np.bincount(rows, minlength=n * SA))
    row_start = np.empty((n, SA + 1), dtype=np.int64)
    row_start[:, :SA] = offsets[:-1].reshape(n, SA)
    row_start[:, SA] = offsets[SA::SA]
    row_sums = np.zeros(n * SA)
    np.add.at(row_sums, rows, np.abs(continuation))
    contraction = row_sums.reshape(n, SA).max(axis=1, initial=0.0)
    if start_policy is None:
        policy = np.empty((n, S), dtype=np.int64)
        for i in range(n):
            module_solver.greedy_on_reward(R[i], allowed_flat[i], policy[i])
    else:
        policy = np.ascontiguousarray(start_policy.expand(*batch, S).reshape(n, S).numpy(),
                                      dtype=np.int64).copy()
    q = np.empty((n, S, A))
    iterations = np.empty(n, dtype=np.int64)
    converged = np.empty(n, dtype=np.bool_)
    limit = module_solver.DIRECT_STATES if direct_states is None else int(direct_states)
    module_solver.solve_terms(R, row_start, (cells % S).astype(np.int64), continuation,
                              allowed_flat, policy,
                              (int(max_iterations), IMPROVEMENT_TIE_TOLERANCE, limit,
                               contraction), (q, iterations, converged))
    if not converged.all():
        log.info("policy iteration hit its cap of %d steps in %d of %d problems",
                 max_iterations, int((~converged).sum()), n)
    return LspiResult(q=torch.from_numpy(q).reshape(*batch, S, A),
                      policy=torch.from_numpy(policy).reshape(*batch, S),
                      iterations=torch.from_numpy(iterations).reshape(batch),
                      converged=torch.from_numpy(converged).reshape(batch))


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
) -> TabularTerms:
    """The fast path's terms for M modules solved on one model (docs/design.md#lspi-solvers),
    built by the agent's compiled terms kernel.

    Args:
        p, d: ``[*B, S, A, S]`` the model's probabilities and durations.
        reward, termination: broadcastable to ``[*B, M, S, A, S]``: each module's r and z
            (only their values on the support, p > 0, are read).
        gamma: discount, in [0, 1).
        rate: ``[M]`` bool: modules whose reward is paid per primitive step (progressor).
        optimistic: ``[M]`` bool: modules for which an untried primitive counts as a step to
            an unvisited state, reward 1 and termination 1 (the explorer).
        primitive: ``[A]`` bool, which actions are primitives: the first P (needed with
            ``optimistic``).

    Returns:
        Terms with batch shape ``[*B, M]``.
    """
    model_batch = p.shape[:-3]
    S, A = p.shape[-3], p.shape[-2]
    if reward.dim() < 4 or termination.dim() < 4:
        raise ValueError("reward and termination need a module axis: [*B, M, S, A, S]")
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must be in [0, 1), got {gamma!r}")
    M = torch.broadcast_shapes(reward.shape, termination.shape)[-4]
    full = (*model_batch, M, S, A, S)
    rate_m = torch.as_tensor(rate, dtype=torch.bool).expand(M).numpy().copy()
    optimistic_m = torch.as_tensor(optimistic, dtype=torch.bool).expand(M).numpy().copy()
    n_primitives = leading_primitives(primitive, A) if optimistic_m.any() else 0
    support = (p > 0).unsqueeze(-4)
    model = AugmentedMarkovModel(S, A, M, batch_shape=model_batch)
    model.load_dense(p=p.double(), d=d.double() * (p > 0),
                     r=torch.where(support, reward.double().expand(full), 0.0),
                     z=torch.where(support, termination.double().expand(full), 0.0))
    n = model.batch_shape.numel()
    most = int(model.entries().max()) if n else 0
    R = np.empty((n, M, S * A))
    row_start = np.empty((n, S * A + 1), dtype=np.int64)
    successor, continuation = np.empty((n, most), dtype=np.int64), np.empty((n, M, most))
    sources = np.arange(M, dtype=np.int64)
    counts = module_solver.model_terms(model.layout, S, (sources, sources, rate_m, optimistic_m,
                                                         np.zeros(M)),
                                       n_primitives, float(gamma), R, row_start,
                                       (successor, continuation))
    parts: list[list[np.ndarray]] = [[], [], [], [], []]
    for b in range(n):
        E = int(counts[b])
        pair = np.repeat(np.arange(S * A), np.diff(row_start[b]))[:E]
        for m in range(M):
            for i, part in enumerate((np.full(E, b * M + m), pair // A, pair % A,
                                      successor[b, :E], continuation[b, m, :E])):
                parts[i].append(part)
    joined = [np.concatenate(part) if part else np.zeros(0) for part in parts]
    index = torch.from_numpy(np.stack(joined[:4]).astype(np.int64))
    return TabularTerms(R_sa=torch.from_numpy(R).reshape(*model_batch, M, S, A), index=index,
                        continuation=torch.from_numpy(joined[4].astype(np.float64)))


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
    direct_states: int | None = None,
) -> LspiResult:
    """:func:`model_terms` then :func:`policy_iteration`: every module's Q on one model."""
    terms = model_terms(p, d, reward, termination, gamma=gamma, rate=rate,
                        optimistic=optimistic, primitive=primitive)
    return policy_iteration(terms, allowed, start_policy=start_policy,
                            max_iterations=max_iterations, direct_states=direct_states)
