"""Pieces shared by the LSPI solvers: the result type, Eq. 9's reward scale, greedy
improvement with stable tie-breaking, and a linear solve with a least-squares fallback."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

IMPROVEMENT_TIE_TOLERANCE = 1e-10
"""Policy improvement's tie: an action whose Q-value is within this of the best counts as
best, and the current policy's action is then kept. The Q-values come out of a linear solve,
so two equally good actions differ by its rounding; without the tolerance they could trade
places on every step and policy iteration would never become stable. (Acting has its own,
smaller tie, :data:`tactile_rl.agent.engine.ACTING_TIE_TOLERANCE`: there a tie is broken by a
seeded draw, not by keeping an incumbent.)"""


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


def leading_primitives(primitive: Tensor | None, n_actions: int) -> int:
    """How many primitives the mask ``primitive`` ``[A]`` marks, which must be the first
    actions (as in :class:`tactile_rl.agent.layout.ModuleLayout`): the optimism's
    ``n_primitives`` (docs/design.md#explorer-optimism)."""
    if primitive is None:
        raise ValueError("optimistic modules need the primitive action mask")
    mask = torch.as_tensor(primitive).bool()
    n_primitives = int(mask.sum())
    if not torch.equal(mask, torch.arange(n_actions) < n_primitives):
        raise ValueError("the primitives must be the first actions (as in ModuleLayout)")
    return n_primitives


def reward_scale(duration: Tensor, gamma: float, rate: bool | Tensor) -> Tensor:
    """How a reward observed on a transition of ``duration`` steps enters b.

    ``gamma^(d-1)`` (Eq. 9: paid once at the end of the call), or, for a reward that is a
    rate paid on every primitive step of the call (the progressor's),
    ``sum_{t<d} gamma^t = (1 - gamma^d) / (1 - gamma)``.
    """
    once = gamma ** (duration - 1.0)
    per_step = duration.clone() if gamma == 1.0 else (1.0 - gamma**duration) / (1.0 - gamma)
    rate = torch.as_tensor(rate, dtype=torch.bool)
    return torch.where(rate, per_step, once)


def greedy(q: Tensor, allowed: Tensor, prefer: Tensor | None = None) -> Tensor:
    """argmax of ``q [..., S, A]`` over ``allowed`` (broadcastable bool), keeping ``prefer``
    ``[..., S]`` where it is within :data:`IMPROVEMENT_TIE_TOLERANCE` of the maximum;
    otherwise the lowest maximising index."""
    masked = q.masked_fill(~allowed, float("-inf"))
    best_value, best = masked.max(dim=-1)
    if prefer is None:
        return best
    prefer_value = masked.gather(-1, prefer.unsqueeze(-1)).squeeze(-1)
    keep = prefer_value >= best_value - IMPROVEMENT_TIE_TOLERANCE
    return torch.where(keep, prefer, best)


def solve_linear(lhs: Tensor, rhs: Tensor) -> Tensor:
    """Batched ``lhs x = rhs`` (rhs ``[..., n]``) with a least-squares fallback for the
    systems that LU finds singular or that come out non-finite."""
    solution, info = torch.linalg.solve_ex(lhs, rhs.unsqueeze(-1))
    solution = solution.squeeze(-1)
    broken = (info != 0) | ~torch.isfinite(solution).all(dim=-1)
    if broken.any():
        fallback = torch.linalg.lstsq(lhs[broken], rhs[broken].unsqueeze(-1), driver="gelsd")
        solution[broken] = fallback.solution.squeeze(-1)
    return solution
