"""The public sample entry point: tabular LSPI on plain arrays of transitions."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from tactile_rl.lspi.common import reward_scale
from tactile_rl.lspi.tabular import TabularTerms, policy_iteration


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
    visits = torch.zeros(n_pairs, dtype=torch.float64).index_add_(
        0, pair, torch.ones(n, dtype=torch.float64))
    reward_sum = torch.zeros(n_pairs, dtype=torch.float64).index_add_(
        0, pair, reward_scale(dur, gamma, False) * r)
    R_sa = (reward_sum / visits.clamp(min=1.0)).reshape(1, n_states, n_actions)
    # One entry of T per distinct (s, a, s'): the mean of gamma^d (1 - z) over its samples.
    transition, inverse = torch.unique(pair * n_states + s2, return_inverse=True)
    continuation = torch.zeros(transition.shape[0], dtype=torch.float64).index_add_(
        0, inverse, gamma**dur * (1.0 - term))
    entry_pair = transition // n_states
    continuation = continuation / visits[entry_pair]
    index = torch.stack([torch.zeros_like(transition), entry_pair // n_actions,
                         entry_pair % n_actions, transition % n_states])
    terms = TabularTerms(R_sa=R_sa, index=index, continuation=continuation)
    allowed = torch.ones(n_states, n_actions, dtype=torch.bool)
    return policy_iteration(terms, allowed, max_iterations=max_iterations).q[0]
