"""LSPI's fast path for every module of an agent (or a batch of agents) on its model.

Each module's problem (docs/design.md#module-problems) is defined once, in
:mod:`tactile_rl.agent.problems`; the solver takes it as arrays.

All modules share the model's supported transitions, so the terms of Eqs. 8-9 are kept per
supported entry and module (``R_sa = sum_s' p scale(d) r``, ``T = p gamma^d (1 - z)``), and
exact policy iteration solves ``(I - T_pi) V = R_pi`` per (agent, module), then
``Q = R_sa + T V``. The loops are compiled, one agent at a time
(:func:`tactile_rl.kernels.module_solver.solve_agents`): a batch of hundreds of agents solves
in the time its supported entries take. :func:`tactile_rl.lspi.solve_model` on the stacked
module rewards gives the same solution (tested).
"""

from __future__ import annotations

import functools
import logging

import numpy as np
import torch
from torch import Tensor

from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.layout import ModuleLayout, allowed_actions
from tactile_rl.agent.problems import (
    ModuleProblems,
    inskill_call_gains,
    novelty,
    per_call_rewards,
)
from tactile_rl.kernels.module_solver import DIRECT_STATES, solve_agents
from tactile_rl.lspi import LspiResult
from tactile_rl.lspi.common import IMPROVEMENT_TIE_TOLERANCE
from tactile_rl.markov_model import AugmentedMarkovModel

log = logging.getLogger(__name__)

_NO_VALUES = np.zeros((0, 0, 0))
"""``start_values`` when the solver starts from none."""


@functools.lru_cache(maxsize=64)
def _allowed(layout: ModuleLayout, primitives_only: bool, n: int, S: int) -> np.ndarray:
    """Each module's action set as the kernel reads it, ``[n, M, S, A]`` (a broadcast view)."""
    allowed = allowed_actions(layout, primitives_only)
    return np.broadcast_to(allowed[None, :, None, :], (n, *allowed.shape[:1], S,
                                                       allowed.shape[1]))


def solve_modules(model: AugmentedMarkovModel, layout: ModuleLayout, config: AgentConfig,
                  progress: Tensor | np.ndarray, start_policy: Tensor | np.ndarray | None = None,
                  primitives_only: bool = False,
                  problems: ModuleProblems | None = None,
                  start_q: Tensor | np.ndarray | None = None,
                  direct_states: int | None = None) -> LspiResult:
    """Exact tabular LSPI (policy iteration) for every module of every agent at once.

    Args:
        progress: ``[*B, k]`` the inSkills' intrinsic rewards (under the ``per-state`` form
            the progressor's rewards come from the model per state,
            :func:`tactile_rl.agent.problems.inskill_call_gains`).
        start_policy: ``[*B, M, S]`` the previous solve's greedy actions (a warm start);
            default greedy on the one-step reward.
        primitives_only: every module that may use primitives uses nothing else.
        problems: ``ModuleProblems.of(layout, config)``, if the caller holds it already.
        start_q: ``[*B, M, S, A]`` the previous solve's Q: an iterative evaluation starts
            from its V under ``start_policy`` (a warm start); default the start policy's
            one-step reward.
        direct_states: the largest |S| evaluated by the exact LU solve (default
            :data:`tactile_rl.kernels.module_solver.DIRECT_STATES`); above, Gauss-Seidel to
            within 1e-11 (docs/design.md#sparse-solver).

    Returns:
        ``q`` ``[*B, M, S, A]``, ``policy`` ``[*B, M, S]`` and per (agent, module)
        ``iterations`` and ``converged``.
    """
    batch, S, A = model.batch_shape, model.n_states, model.n_actions
    n, M, k = batch.numel(), layout.n_modules, layout.k
    if tuple(progress.shape) != (*batch, k):
        raise ValueError(f"progress has shape {tuple(progress.shape)}, expected {(*batch, k)}")
    use_start = start_policy is not None
    if start_policy is not None and tuple(start_policy.shape) != (*batch, M, S):
        raise ValueError(f"start_policy has shape {tuple(start_policy.shape)}, expected "
                         f"{(*batch, M, S)}")
    start = (np.zeros((n, M, S), dtype=np.int64) if start_policy is None
             else np.ascontiguousarray(np.asarray(start_policy), dtype=np.int64).reshape(n, M, S))
    q = np.empty((n, M, S, A))
    policy = np.empty((n, M, S), dtype=np.int64)
    iterations = np.empty((n, M), dtype=np.int64)
    converged = np.empty((n, M), dtype=np.bool_)
    if problems is None:
        problems = ModuleProblems.of(layout, config)
    gains = inskill_call_gains(model, np.asarray(progress), k)  # [n, S, k]
    limit = DIRECT_STATES if direct_states is None else int(direct_states)
    use_values = start_q is not None and start_policy is not None and limit < S
    values = _NO_VALUES
    if use_values:  # V of the previous solve under the start policy
        previous = np.asarray(start_q, dtype=np.float64).reshape(n, M, S, A)
        values = np.ascontiguousarray(np.take_along_axis(previous, start[..., None],
                                                         axis=-1)[..., 0])
    solve_agents(model.layout, S, novelty(model, layout.n_primitives),
                 per_call_rewards(layout, config, gains), problems.arrays(),
                 _allowed(layout, primitives_only, n, S), (use_start, start, use_values, values),
                 (layout.n_primitives, float(config.gamma), int(config.max_policy_iterations),
                  IMPROVEMENT_TIE_TOLERANCE, limit),
                 (q, policy, iterations, converged))
    if not converged.all():
        log.info("policy iteration hit its cap of %d steps in %d of %d problems",
                 config.max_policy_iterations, int((~converged).sum()), converged.size)
    result = LspiResult(q=torch.from_numpy(q), policy=torch.from_numpy(policy),
                        iterations=torch.from_numpy(iterations),
                        converged=torch.from_numpy(converged))
    if len(batch) != 1:  # the arrays are [n, ...]: give them the model's batch dimensions
        result = LspiResult(q=result.q.reshape(*batch, M, S, A),
                            policy=result.policy.reshape(*batch, M, S),
                            iterations=result.iterations.reshape(*batch, M),
                            converged=result.converged.reshape(*batch, M))
    return result
