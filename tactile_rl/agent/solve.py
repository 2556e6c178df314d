"""LSPI's fast path for every module of an agent (or a batch of agents) on its model.

Each module's problem (DESIGN 2.1, 2.4) is built from the model's tensors directly:

* inSkills and exSkills: the model's r_j and z_j;
* the explorer: reward exp(-c(s')) from the primitives' arrival counts, no termination, and
  with optimism an untried primitive worth 1;
* the progressor: a reward per called module (the inSkill's progress, r_x for the explorer),
  paid per primitive step of the call (or once, the literal reading), no termination.

All modules share the model's supported transitions, so the terms of Eqs. 8-9 are kept per
supported entry and module, ``[E, M]`` (``R_sa = sum_s' p scale(d) r``, ``T = p gamma^d
(1 - z)``), and exact policy iteration runs on them for every module of every agent at once:
``(I - M_pi) V = R_pi`` per (agent, module), ``Q = R_sa + T V`` as one scatter over entries.
Nothing of size ``[*B, M, S, A, S]`` is formed: a batch of hundreds of agents solves in the
time its supported entries take. :func:`tactile_rl.lspi.solve_model` on the stacked module
rewards gives the same solution (tested).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import torch
from torch import Tensor

from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.lspi import LspiResult, TabularTerms, greedy
from tactile_rl.lspi.common import solve_linear
from tactile_rl.markov_model import AugmentedMarkovModel

log = logging.getLogger(__name__)


@dataclass
class EntryTerms:
    """Every module's terms on the supported entries of ``n`` agents' models.

    Attributes:
        R: ``[n, S, A, M]`` expected scaled one-step reward (Eq. 9).
        agent, s, a, s_next: ``[E]`` the supported transitions, agent-major.
        continuation: ``[E, M]`` ``p gamma^d (1 - z)`` (Eq. 8).
        row_start, row_count: ``[n * S * A]`` where each (agent, s, a)'s entries start in
            the lists and how many there are (the entries are sorted by that row).
    """

    R: Tensor
    agent: Tensor
    s: Tensor
    a: Tensor
    s_next: Tensor
    continuation: Tensor
    row_start: Tensor
    row_count: Tensor

    def select(self, keep: Tensor) -> EntryTerms:
        """The entries where ``keep`` ([E] bool) holds (the row index then no longer
        applies and is dropped)."""
        empty = torch.zeros(0, dtype=torch.long)
        return EntryTerms(self.R, self.agent[keep], self.s[keep], self.a[keep],
                          self.s_next[keep], self.continuation[keep], empty, empty)


def entry_terms(model: AugmentedMarkovModel, layout: ModuleLayout, config: AgentConfig,
                progress: Tensor) -> EntryTerms:
    """The terms of every module from the model's supported entries.

    Args:
        progress: ``[*B, k]`` the inSkills' intrinsic rewards (the progressor pays them).
    """
    k, P, gamma = layout.k, layout.n_primitives, config.gamma
    S, A = model.n_states, model.n_actions
    n, flat = math.prod(model.batch_shape), S * A * S
    p, d = model.p.reshape(n, flat), model.d.reshape(n, flat)
    agent, entry = entries = model.support_entries()
    p_e, d_e = p[agent, entry], d[agent, entry]  # [E]
    tracked = model.tracked_index(entries)  # [k + exSkills, E], read module by module
    r_e, z_e = model.r.reshape(-1)[tracked].T, model.z.reshape(-1)[tracked].T  # [E, k + x]
    pair, s_next = entry // S, entry % S  # pair = s * A + a
    action = pair % A
    discount = gamma**d_e  # gamma^d
    delayed = gamma ** (d_e - 1.0)
    once = (p_e * delayed).unsqueeze(-1)  # Eq. 9: gamma^(d - 1), paid at the end
    continuation = (p_e * discount).unsqueeze(-1)  # Eq. 8 without termination
    # The explorer: exp(-c(s')) over the primitives' arrivals.
    primitive_rows = (torch.arange(S * A) % A < P).to(p.dtype)  # (s, a) rows of primitives
    arrivals = primitive_rows @ model.counts.reshape(n, S * A, S)  # [n, S']
    novelty = torch.exp(-arrivals)[agent, s_next]
    # The progressor: a reward per called module, paid per step of the call (or once).
    per_call = torch.zeros(n, A, dtype=p.dtype)
    per_call[:, P:P + k] = progress.reshape(n, k)
    per_call[:, layout.explorer_action] = config.r_x
    if config.progressor_reward_per_step:
        scale = d_e.clone() if gamma == 1.0 else (1.0 - discount) / (1.0 - gamma)
    else:
        scale = delayed
    paid = p_e * scale * per_call[agent, action]
    reward_e = torch.cat([once * r_e[:, :k], once * novelty.unsqueeze(-1), paid.unsqueeze(-1),
                          once * r_e[:, k:]], dim=-1)  # [E, M] in layout order
    continuation_e = torch.cat([continuation * (1.0 - z_e[:, :k]), continuation, continuation,
                                continuation * (1.0 - z_e[:, k:])], dim=-1)
    M = reward_e.shape[-1]
    R = torch.zeros(n * S * A, M, dtype=p.dtype)
    R.index_add_(0, agent * (S * A) + pair, reward_e)
    R = R.reshape(n, S, A, M)
    if config.explorer_optimism:  # an untried primitive: a step to an unvisited state
        tried = torch.zeros(n * S * A, dtype=torch.bool)
        tried[agent * (S * A) + pair] = True
        untried = ~tried.reshape(n, S, A) & layout.primitive_mask()
        R[..., layout.explorer] = torch.where(untried, 1.0, R[..., layout.explorer])
    row_count = torch.bincount(agent * (S * A) + pair, minlength=n * S * A)
    row_start = torch.cumsum(row_count, 0) - row_count
    return EntryTerms(R, agent, pair // A, action, s_next, continuation_e, row_start, row_count)


def module_terms(model: AugmentedMarkovModel, layout: ModuleLayout, config: AgentConfig,
                 progress: Tensor) -> TabularTerms:
    """The same terms as :class:`tactile_rl.lspi.TabularTerms`, batch ``[*B, M]`` (for
    inspection and for :func:`tactile_rl.lspi.policy_iteration`)."""
    terms = entry_terms(model, layout, config, progress)
    S, A, M = terms.R.shape[1:]
    problem = terms.agent.unsqueeze(-1) * M + torch.arange(M)  # [E, M]
    expand = (-1, M)
    index = torch.stack([problem.reshape(-1),
                         terms.s.unsqueeze(-1).expand(expand).reshape(-1),
                         terms.a.unsqueeze(-1).expand(expand).reshape(-1),
                         terms.s_next.unsqueeze(-1).expand(expand).reshape(-1)])
    R_sa = terms.R.permute(0, 3, 1, 2).reshape(*model.batch_shape, M, S, A)
    return TabularTerms(R_sa=R_sa, index=index, continuation=terms.continuation.reshape(-1))


def evaluate(terms: EntryTerms, entries: EntryTerms, local: Tensor, policy: Tensor,
             agents: Tensor, problems: Tensor) -> Tensor:
    """Q of every module of ``agents`` under ``policy``.

    Args:
        terms: every agent's terms (with the row index).
        entries: the entries of ``agents`` only.
        local: ``[n]`` each agent's position in ``agents`` (-1 if absent).
        policy: ``[m, M, S]`` the agents' greedy actions.
        problems: ``[m, M]`` bool, the (agent, module) systems to solve; the others get V = 0
            (their Q is not used).

    Returns:
        ``[m, S, A, M]``.
    """
    R = terms.R[agents]  # [m, S, A, M]
    m, S, A, M = R.shape
    # M_pi: the entries of each problem's chosen rows (agent, s, policy(s)).
    rows = ((agents[:, None, None] * S + torch.arange(S)) * A + policy).reshape(-1)
    count = terms.row_count[rows]
    owner = torch.repeat_interleave(torch.arange(rows.numel()), count)  # (agent, m, s) flat
    offset = torch.arange(owner.numel()) - (torch.cumsum(count, 0) - count)[owner]
    e = terms.row_start[rows][owner] + offset
    problem, state = owner // S, owner % S
    M_pi = torch.zeros(m * M, S, S, dtype=R.dtype)
    M_pi[problem, state, terms.s_next[e]] = terms.continuation[e, problem % M]
    M_pi = M_pi.reshape(m, M, S, S)
    R_pi = R.gather(2, policy.transpose(1, 2).unsqueeze(2)).squeeze(2).transpose(1, 2)
    eye = torch.eye(S, dtype=R.dtype)
    if bool(problems.all()):
        V = solve_linear(eye - M_pi, R_pi)  # [m, M, S]
    else:
        V = torch.zeros(m, M, S, dtype=R.dtype)
        V[problems] = solve_linear(eye - M_pi[problems], R_pi[problems])
    agent = local[entries.agent]
    V_next = V.transpose(1, 2).contiguous()[agent, entries.s_next]  # [E, M]
    flat_rows = (agent * S + entries.s) * A + entries.a
    Q = R.reshape(m * S * A, M).index_add(0, flat_rows, entries.continuation * V_next)
    return Q.reshape(m, S, A, M)


def solve_modules(model: AugmentedMarkovModel, layout: ModuleLayout, config: AgentConfig,
                  progress: Tensor, start_policy: Tensor | None = None,
                  primitives_only: bool = False) -> LspiResult:
    """Exact tabular LSPI (policy iteration) for every module of every agent at once.

    Args:
        progress: ``[*B, k]`` the inSkills' intrinsic rewards.
        start_policy: ``[*B, M, S]`` the previous solve's greedy actions (a warm start);
            default greedy on the one-step reward.
        primitives_only: every module that may use primitives uses nothing else.

    Returns:
        ``q`` ``[*B, M, S, A]``, ``policy`` ``[*B, M, S]`` and per (agent, module)
        ``iterations`` and ``converged``.
    """
    batch, S, A = model.batch_shape, model.n_states, model.n_actions
    terms = entry_terms(model, layout, config, progress)
    n, M = terms.R.shape[0], terms.R.shape[-1]
    allowed = layout.static_actions(primitives_only).unsqueeze(1)  # [M, 1, A]
    q = terms.R.permute(0, 3, 1, 2).contiguous()  # [n, M, S, A]
    policy = (greedy(q, allowed) if start_policy is None
              else start_policy.reshape(n, M, S).clone())
    iterations = torch.zeros(n, M, dtype=torch.long)
    converged = torch.zeros(n, M, dtype=torch.bool)
    changing = torch.ones(n, M, dtype=torch.bool)  # problems whose policy still changes
    agents = torch.arange(n)  # the agents with such a problem
    entries = terms  # their entries
    for _ in range(config.max_policy_iterations):
        local = torch.full((n,), -1, dtype=torch.long)
        local[agents] = torch.arange(agents.numel())
        unsettled = changing[agents]  # [m, M]
        q_agents = evaluate(terms, entries, local, policy[agents], agents,
                            unsettled).permute(0, 3, 1, 2)  # [m, M, S, A]
        q[agents] = torch.where(unsettled[..., None, None], q_agents, q[agents])
        new_policy = greedy(q_agents, allowed, prefer=policy[agents])
        stable = (new_policy == policy[agents]).all(dim=-1) | ~unsettled
        iterations[agents] += unsettled.long()
        converged[agents] |= stable
        policy[agents] = torch.where(unsettled[..., None], new_policy, policy[agents])
        changing[agents] = ~stable
        still = changing[agents].any(dim=-1)
        if not still.all():  # keep the entries of the agents still changing
            agents = agents[still]
            keep = torch.zeros(n, dtype=torch.bool)
            keep[agents] = True
            entries = entries.select(keep[entries.agent])
        if agents.numel() == 0:
            break
    if not converged.all():
        log.info("policy iteration hit its cap of %d steps in %d of %d problems",
                 config.max_policy_iterations, int((~converged).sum()), converged.numel())
    return LspiResult(q=q.reshape(*batch, M, S, A), policy=policy.reshape(*batch, M, S),
                      iterations=iterations.reshape(*batch, M),
                      converged=converged.reshape(*batch, M))
