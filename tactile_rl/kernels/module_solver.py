"""Every module's LSPI fast path (tabular policy iteration), one agent at a time, on the
model's compact layout (:mod:`tactile_rl.kernels.sparse_rows`).

For each agent the supported transitions (p > 0) are listed once per (s, a) row; every
module's terms of Eqs. 8-9 are kept on them:

* ``R(s, a) = sum_s' p scale(d) r(s, a, s')`` (Eq. 9; ``scale = gamma^(d - 1)``, or for the
  progressor's per-step rate ``sum_{t<d} gamma^t``),
* ``T(s, a, s') = p gamma^d (1 - z(s, a, s'))`` (Eq. 8),

and each module's policy iteration evaluates ``(I - T_pi) V = R_pi`` and improves greedily,
keeping the current action on ties. The evaluation is exact (an LU solve of |S| unknowns,
O(S^2) per step) for at most :data:`DIRECT_STATES` states, and otherwise Gauss-Seidel sweeps
over the states whose policy row has successors, warm-started, until the sweep's change
bounds the error of V below :data:`SWEEP_ERROR` (O(entries) per sweep; the crossover was
measured, docs/design.md#sparse-solver). The kernel knows nothing
of module kinds: each module's reward and termination sources, rate and optimism come in as
arrays, defined once in :mod:`tactile_rl.agent.problems`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tactile_rl.kernels import sparse_rows
from tactile_rl.kernels.cache_guard import drop_stale_caches
from tactile_rl.kernels.sparse_rows import COUNT, D, P

DIRECT_STATES = 150
"""Up to this many states, policy evaluation is the exact LU solve; above, Gauss-Seidel."""
SWEEP_ERROR = 1e-11
"""Gauss-Seidel stops when the bound on V's error, ``gamma / (1 - gamma)`` times the last
sweep's largest change, is below this."""
MAX_SWEEPS = 1_000_000
"""A cap on Gauss-Seidel sweeps per evaluation (reached only by a non-contracting system)."""
OPTIMISTIC_REWARD = 1.0
"""Explorer optimism (docs/design.md#explorer-optimism): for an optimistic module, an untried
primitive (s, a) (:func:`untried_primitive`) is one pseudo-sample of weight 1, duration 1,
this reward (exp(-0), a new state's) and termination 1: R(s, a) is this and T(s, a, .) is 0
(Eqs. 8-9)."""


@njit(cache=True)
def untried_primitive(a, n_primitives, n_successors):  # pragma: no cover - compiled
    """Whether (s, a) gets the optimism: a primitive (the first ``n_primitives`` actions) with
    no supported successor."""
    return a < n_primitives and n_successors == 0


@njit(cache=True)
def untried_primitives(successors, n_primitives, out):  # pragma: no cover - compiled
    """:func:`untried_primitive` of every pair, ``successors`` ``[S, A]`` the supported
    successors per pair, into ``out`` ``[S, A]`` bool."""
    for s in range(successors.shape[0]):
        for a in range(successors.shape[1]):
            out[s, a] = untried_primitive(a, n_primitives, successors[s, a])


@njit(cache=True)
def _solve_system(system: np.ndarray, x: np.ndarray) -> None:  # pragma: no cover - compiled
    """Solve the augmented system ``system = [lhs | rhs]`` (``[S, S + 1]``, overwritten) into
    ``x`` by Gaussian elimination with partial pivoting.

    The systems are ``I - T_pi`` whose rows sum T to at most gamma < 1 (p sums to 1 per row,
    d >= 1, 0 <= z <= 1): strictly diagonally dominant, so never singular. A zero pivot or a
    non-finite solution therefore means non-finite values in the model, and is an error.
    """
    S = x.shape[0]
    singular = False
    columns = np.empty(S + 1, dtype=np.int64)  # the pivot row's nonzero columns
    for col in range(S):
        pivot = col
        for row in range(col + 1, S):
            if abs(system[row, col]) > abs(system[pivot, col]):
                pivot = row
        if system[pivot, col] == 0.0:
            singular = True
            break
        if pivot != col:
            for c in range(col, S + 1):
                system[col, c], system[pivot, c] = system[pivot, c], system[col, c]
        # Only the pivot row's nonzero entries change the rows below (the transitions are
        # sparse). Skipping the zeros gives the dense loop's values exactly: v - f * 0 is v
        # for every v here, since no entry is ever -0.0 (none is at the start, and x - y
        # rounds an exact zero to +0.0).
        n_columns = 0
        for c in range(col, S + 1):
            if system[col, c] != 0.0:
                columns[n_columns] = c
                n_columns += 1
        for row in range(col + 1, S):
            factor = system[row, col] / system[col, col]
            if factor != 0.0:
                for i in range(n_columns):
                    c = columns[i]
                    system[row, c] -= factor * system[col, c]
    if not singular:
        for row in range(S - 1, -1, -1):
            value = system[row, S]
            for c in range(row + 1, S):
                if system[row, c] != 0.0:
                    value -= system[row, c] * x[c]
            x[row] = value / system[row, row]
        if np.all(np.isfinite(x)):
            return
    raise FloatingPointError("policy evaluation met a singular or non-finite system: the "
                             "model's rewards or terminations hold non-finite values")


@njit(cache=True)
def _finite(R: np.ndarray, continuation: np.ndarray, E: int) -> bool:  # pragma: no cover
    """Whether every term is finite: ``R`` ``[M, SA]`` and the first ``E`` entries of each
    module's ``continuation`` (without the temporaries of ``np.isfinite``)."""
    for m in range(R.shape[0]):
        for sa in range(R.shape[1]):
            if not np.isfinite(R[m, sa]):
                return False
    for m in range(continuation.shape[0]):
        for e in range(E):
            if not np.isfinite(continuation[m, e]):
                return False
    return True


@njit(cache=True)
def novelty(model, n_states, n_primitives):  # pragma: no cover - compiled
    """exp(-c(s')) per agent and s', c = recorded primitive transitions into s'; returns
    ``[n, S]``."""
    out = np.empty((model[0].shape[0], n_states))
    sparse_rows.arrivals(model, n_states, n_primitives, out)
    for b in range(out.shape[0]):
        for s2 in range(n_states):
            out[b, s2] = np.exp(-out[b, s2])
    return out


@njit(cache=True)
def _terms(model, b, n_states, novelty, per_call, problems, n_primitives, gamma, R,
           continuation, entry_next, row_start):  # pragma: no cover - compiled
    """Agent b's terms of Eqs. 8-9 for every module: ``R`` ``[M, SA]``, ``continuation``
    ``[M, E]`` and ``entry_next`` ``[E]`` on its supported entries, listed by row
    (``row_start`` ``[SA + 1]``); returns E."""
    starts, lengths, _, _, successor, values = model
    reward_source, termination_source, rate, optimistic, bonus = problems
    SA = starts.shape[1]
    A = SA // n_states
    M = R.shape[0]
    r0, z0 = 3, 3 + (values.shape[2] - 3) // 4
    log_gamma = np.log(gamma) if gamma > 0.0 else 0.0
    inverse_gamma = 1.0 / gamma if gamma > 0.0 else 0.0
    inverse_rest = 1.0 / (1.0 - gamma)  # gamma < 1 (AgentConfig checks it)
    R[:, :] = 0.0
    E = 0
    for sa in range(SA):
        s, a = sa // A, sa % A
        row_start[sa] = E
        first = starts[b, sa]
        for e in range(first, first + lengths[b, sa]):
            pv = values[b, e, P]
            if pv <= 0.0:
                continue
            s2 = successor[b, e]
            dv = values[b, e, D]
            if dv == 1.0:  # a primitive step: exact, and the commonest case
                discount, delayed = gamma, 1.0
            elif gamma > 0.0:  # one exp instead of two powers
                discount = np.exp(dv * log_gamma)
                delayed = discount * inverse_gamma
            else:
                discount, delayed = gamma**dv, gamma ** (dv - 1.0)
            step = pv * discount  # Eq. 8 without termination
            # Eq. 9: gamma^(d - 1), paid at the end; a rate: sum_{t<d} gamma^t.
            rate_scale = (1.0 - discount) * inverse_rest
            arrival, call = novelty[b, s2], per_call[b, s, a]
            for m in range(M):
                source = reward_source[m]
                if source >= 0:
                    reward = values[b, e, r0 + source]
                elif source == -1:  # REWARD_FROM_NOVELTY
                    reward = arrival
                elif source == -2:  # REWARD_PER_CALL
                    reward = call
                else:  # REWARD_COUNT_BONUS: paid per (s, a) below
                    reward = 0.0
                scale = rate_scale if rate[m] else delayed
                R[m, sa] += pv * scale * reward
                ending = termination_source[m]
                continuation[m, E] = step * (1.0 - values[b, e, z0 + ending]) \
                    if ending >= 0 else step  # NEVER_TERMINATES
            entry_next[E] = s2
            E += 1
        if untried_primitive(a, n_primitives, E - row_start[sa]):
            for m in range(M):
                if optimistic[m]:
                    R[m, sa] = OPTIMISTIC_REWARD  # a step to a new state, then the end
                elif reward_source[m] == -3:  # the count bonus's V_max (R-max's optimism)
                    R[m, sa] = bonus[m] * inverse_rest
        elif row_start[sa] < E:
            for m in range(M):
                if reward_source[m] == -3 and bonus[m] > 0.0:  # MBIE-EB: beta / sqrt(n(s, a))
                    tried = 0.0
                    for e in range(first, first + lengths[b, sa]):
                        tried += values[b, e, COUNT]
                    if tried > 0.0:
                        R[m, sa] += bonus[m] / np.sqrt(tried)
    row_start[SA] = E
    return E


@njit(cache=True)
def _evaluate_direct(R, kept_on, entry_next, row_start, policy, A, system,
                     V):  # pragma: no cover - compiled
    """V of ``policy``: the exact LU solve of ``(I - T_pi) V = R_pi`` (``R`` ``[SA]``)."""
    S = V.shape[0]
    system[:, :] = 0.0
    for s in range(S):
        system[s, s] = 1.0
        sa = s * A + policy[s]
        system[s, S] = R[sa]
        for e in range(row_start[sa], row_start[sa + 1]):
            system[s, entry_next[e]] -= kept_on[e]
    _solve_system(system, V)


@njit(cache=True)
def _evaluate_sweeps(R, kept_on, entry_next, row_start, policy, A, contraction, active,
                     V):  # pragma: no cover - compiled
    """V of ``policy`` by Gauss-Seidel from the V given: states without successors under the
    policy take their reward; the others are swept until ``c / (1 - c)`` times the largest
    change is below :data:`SWEEP_ERROR` (``c = contraction < 1``, a bound on the rows' sums
    of T)."""
    S = V.shape[0]
    n_active = 0
    for s in range(S):
        sa = s * A + policy[s]
        if row_start[sa] == row_start[sa + 1]:
            V[s] = R[sa]
        else:
            active[n_active] = s
            n_active += 1
    # The active states' policy rows gathered once, in sweep order, so that every sweep reads
    # them in sequence: the same products and sums in the same order as on the rows in place.
    first = np.empty(n_active + 1, dtype=np.int64)
    reward = np.empty(n_active)
    n_entries = 0
    for i in range(n_active):
        sa = active[i] * A + policy[active[i]]
        n_entries += row_start[sa + 1] - row_start[sa]
    kept = np.empty(n_entries)
    successor = np.empty(n_entries, dtype=np.int64)
    n_entries = 0
    for i in range(n_active):
        sa = active[i] * A + policy[active[i]]
        first[i] = n_entries
        reward[i] = R[sa]
        for e in range(row_start[sa], row_start[sa + 1]):
            kept[n_entries] = kept_on[e]
            successor[n_entries] = entry_next[e]
            n_entries += 1
    first[n_active] = n_entries
    bound = SWEEP_ERROR * (1.0 - contraction) / contraction if contraction > 0.0 else np.inf
    for _ in range(MAX_SWEEPS):
        change = 0.0
        for i in range(n_active):
            s = active[i]
            value = reward[i]
            for e in range(first[i], first[i + 1]):
                value += kept[e] * V[successor[e]]
            change = max(change, abs(value - V[s]))
            V[s] = value
        if change <= bound:
            break
    if not np.all(np.isfinite(V)):
        raise FloatingPointError("policy evaluation met non-finite values: the model's "
                                 "rewards or terminations hold non-finite values")


@njit(cache=True)
def policy_iteration(R, kept_on, entry_next, row_start, allowed, policy, V, settings, scratch,
                     q_out):  # pragma: no cover - compiled
    """One problem's policy iteration (docs/design.md#sparse-solver); returns
    ``(iterations, converged)``.

    Args:
        R: ``[SA]`` the one-step rewards; ``kept_on``, ``entry_next``: the continuation T and
            successor of each entry, listed by row from ``row_start`` ``[SA + 1]``.
        allowed: ``[S, A]`` bool, the action set.
        policy: ``[S]`` the start policy, improved in place.
        V: ``[S]`` where Gauss-Seidel starts; the last evaluation's V on return.
        settings: ``(max_iterations, tie, direct, contraction)``: with ``direct`` the exact
            LU solve, else Gauss-Seidel (``contraction < 1`` bounds T's row sums).
        scratch: ``(system [S, S + 1] (direct), active [S])``.
        q_out: ``[S, A]`` the Q-values of the last evaluation.
    """
    max_iterations, tie, direct, contraction = settings
    system, active = scratch
    S, A = allowed.shape
    for s in range(S):
        for a in range(A):
            q_out[s, a] = R[s * A + a]
    count = 0
    while count < max_iterations:
        if direct:
            _evaluate_direct(R, kept_on, entry_next, row_start, policy, A, system, V)
        else:
            _evaluate_sweeps(R, kept_on, entry_next, row_start, policy, A, contraction,
                             active, V)
        for sa in range(S * A):
            value = R[sa]
            for e in range(row_start[sa], row_start[sa + 1]):
                value += kept_on[e] * V[entry_next[e]]
            q_out[sa // A, sa % A] = value
        count += 1
        stable = True
        for s in range(S):
            best, choice = -np.inf, -1
            for a in range(A):
                if allowed[s, a] and q_out[s, a] > best:
                    best, choice = q_out[s, a], a
            keep = policy[s]
            kept = q_out[s, keep] if allowed[s, keep] else -np.inf
            if not kept >= best - tie:
                policy[s] = choice
                stable = False
        if stable:
            return count, True
    return count, False


@njit(cache=True)
def greedy_on_reward(R, allowed, policy):  # pragma: no cover - compiled
    """``policy`` ``[S]``: the lowest allowed action of the largest one-step reward."""
    S, A = allowed.shape
    for s in range(S):
        best, choice = -np.inf, 0
        for a in range(A):
            if allowed[s, a] and R[s * A + a] > best:
                best, choice = R[s * A + a], a
        policy[s] = choice


@njit(cache=True)
def solve_agents(model, n_states, novelty, per_call, problems, allowed, start, settings,
                 out):  # pragma: no cover - compiled
    """Solve every module of every agent; results go into ``out``.

    Args:
        model: the compact layout (:mod:`tactile_rl.kernels.sparse_rows`).
        novelty: ``[n, S]`` the reward for arriving in s' (REWARD_FROM_NOVELTY).
        per_call: ``[n, S, A]`` the reward per state and action (REWARD_PER_CALL).
        problems: ``(reward_source, termination_source, rate, optimistic, bonus)``, each ``[M]``
            (:class:`tactile_rl.agent.problems.ModuleProblems`).
        allowed: ``[n, M, S, A]`` bool (broadcast views welcome), each module's action set.
        start: ``(use_start, start_policy [n, M, S], use_values, start_values [n, M, S])``:
            the initial policy (else greedy on the one-step reward) and the V that
            Gauss-Seidel starts from (else the policy's one-step reward).
        settings: ``(n_primitives, gamma, max_iterations, tie, direct_states)``.
        out: ``(q [n, M, S, A], policy [n, M, S], iterations [n, M], converged [n, M])``.
    """
    use_start, start_policy, use_values, start_values = start
    n_primitives, gamma, max_iterations, tie, direct_states = settings
    q_out, policy_out, iterations_out, converged_out = out
    S = n_states
    n, SA = model[0].shape
    M = allowed.shape[1]
    most = 0
    entries = sparse_rows.count_entries(model)
    for b in range(n):
        most = max(most, entries[b])
    entry_next = np.empty(most, dtype=np.int64)
    row_start = np.empty(SA + 1, dtype=np.int64)
    continuation = np.empty((M, most))  # module-major: each module's loops read a row
    R = np.empty((M, SA))
    direct = direct_states >= S
    scratch = (np.empty((S if direct else 0, S + 1)), np.empty(S, dtype=np.int64))
    iteration = (max_iterations, tie, direct, gamma)
    V = np.empty(S)
    policy = np.empty(S, dtype=np.int64)
    for b in range(n):
        E = _terms(model, b, S, novelty, per_call, problems, n_primitives, gamma, R,
                   continuation, entry_next, row_start)
        if not _finite(R, continuation, E):
            raise FloatingPointError("the module terms are not finite: the model's rewards, "
                                     "terminations or the progress hold non-finite values")
        for m in range(M):
            if use_start:
                policy[:] = start_policy[b, m]
            else:
                greedy_on_reward(R[m], allowed[b, m], policy)
            for s in range(S):
                V[s] = start_values[b, m, s] if use_values else R[m, s * (SA // S) + policy[s]]
            count, done = policy_iteration(R[m], continuation[m], entry_next, row_start,
                                           allowed[b, m], policy, V, iteration, scratch,
                                           q_out[b, m])
            policy_out[b, m] = policy
            iterations_out[b, m] = count
            converged_out[b, m] = done


@njit(cache=True)
def model_terms(model, n_states, problems, n_primitives, gamma, R_out, row_start_out,
                entries_out):  # pragma: no cover - compiled
    """Every agent's terms of Eqs. 8-9 for modules whose rewards and terminations are all the
    model's tracked columns (``problems``): ``R_out`` ``[n, M, SA]``, ``row_start_out``
    ``[n, SA + 1]`` (offsets into the agent's entries) and ``entries_out``
    ``(successor [n, E], continuation [n, M, E])``; returns ``[n]`` the entries per agent."""
    successor_out, continuation_out = entries_out
    n, SA = model[0].shape
    no_novelty = np.zeros((n, n_states))
    no_call = np.zeros((n, n_states, SA // n_states))
    counts = np.empty(n, dtype=np.int64)
    for b in range(n):
        counts[b] = _terms(model, b, n_states, no_novelty, no_call, problems, n_primitives,
                           gamma, R_out[b], continuation_out[b], successor_out[b],
                           row_start_out[b])
    return counts


@njit(cache=True)
def solve_terms(R, row_start, entry_next, continuation, allowed, policy, settings,
                out):  # pragma: no cover - compiled
    """Policy iteration of prebuilt problems: ``R`` ``[n, SA]``, ``row_start`` ``[n, SA + 1]``
    into the shared ``entry_next``/``continuation`` ``[E]``, ``allowed`` ``[n, S, A]``,
    ``policy`` ``[n, S]`` (the start, improved in place); ``settings`` ``(max_iterations,
    tie, direct_states, contraction [n])``; ``out`` ``(q [n, S, A], iterations [n],
    converged [n])``."""
    max_iterations, tie, direct_states, contraction = settings
    q_out, iterations_out, converged_out = out
    n, S, A = allowed.shape
    V = np.zeros(S)
    any_direct = direct_states >= S
    for i in range(n):
        any_direct = any_direct or contraction[i] >= 1.0
    scratch = (np.empty((S if any_direct else 0, S + 1)), np.empty(S, dtype=np.int64))
    for i in range(n):
        direct = direct_states >= S or contraction[i] >= 1.0
        for s in range(S):
            V[s] = R[i, s * A + policy[i, s]]
        count, done = policy_iteration(R[i], continuation, entry_next, row_start[i],
                                       allowed[i], policy[i], V,
                                       (max_iterations, tie, direct, contraction[i]), scratch,
                                       q_out[i])
        iterations_out[i] = count
        converged_out[i] = done


drop_stale_caches(__file__, [sparse_rows.__file__],
                  [novelty, _terms, solve_agents, model_terms, solve_terms])
