"""Least-squares policy iteration on the augmented Markov model (Eqs. 4-9, docs/design.md#lspi).

Two solvers give one answer:

* :func:`lspi_general`: LSPI with any feature map phi, from weighted samples (Eqs. 8-9,
  ``w = A^-1 b`` of Eq. 5 with a least-squares fallback when A is singular);
* :func:`policy_iteration` on :class:`TabularTerms`: the tabular fast path in state space,
  batched over modules and agents, by the agent's own compiled solver
  (:mod:`tactile_rl.kernels.module_solver`); :func:`model_terms` builds its terms from the
  model's p, d, r, z and :func:`solve_model` does both.

:func:`lspi_from_samples` is the public entry point on plain arrays of transitions.

State-action pairs with no sample have Q = 0 and are left out of the solve: in the fast path
their rows of ``R_sa`` and ``T`` are empty; in the general solver features that no sample
activates are dropped and an unsampled successor pair is worth 0.
"""

from __future__ import annotations

from tactile_rl.lspi.common import IMPROVEMENT_TIE_TOLERANCE, LspiResult, greedy, reward_scale
from tactile_rl.lspi.general import lspi_general, samples_from_model, tabular_features
from tactile_rl.lspi.samples import lspi_from_samples
from tactile_rl.lspi.tabular import TabularTerms, model_terms, policy_iteration, solve_model

__all__ = [
    "IMPROVEMENT_TIE_TOLERANCE",
    "LspiResult",
    "TabularTerms",
    "greedy",
    "lspi_from_samples",
    "lspi_general",
    "model_terms",
    "policy_iteration",
    "reward_scale",
    "samples_from_model",
    "solve_model",
    "tabular_features",
]
