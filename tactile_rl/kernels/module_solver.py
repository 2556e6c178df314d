"""Every module's LSPI fast path (exact tabular policy iteration), one agent at a time.

For each agent the supported transitions (p > 0) are listed once per (s, a) row; every
module's terms of Eqs. 8-9 are kept on them:

* ``R(s, a) = sum_s' p scale(d) r(s, a, s')`` (Eq. 9; ``scale = gamma^(d - 1)``, or for the
  progressor's per-step rate ``sum_{t<d} gamma^t``),
* ``T(s, a, s') = p gamma^d (1 - z(s, a, s'))`` (Eq. 8),

and each module's policy iteration evaluates ``(I - T_pi) V = R_pi`` by an LU solve of |S|
unknowns and improves greedily, keeping the current action on ties. The kernel knows nothing
of module kinds: each module's reward and termination sources, rate and optimism come in as
arrays, defined once in :mod:`tactile_rl.agent.problems`.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
    """Whether every term is finite: ``R`` ``[SA, M]`` and the first ``E`` entries of each
    module's ``continuation`` (without the temporaries of ``np.isfinite``)."""
    for sa in range(R.shape[0]):
        for m in range(R.shape[1]):
            if not np.isfinite(R[sa, m]):
                return False
    for m in range(continuation.shape[0]):
        for e in range(E):
            if not np.isfinite(continuation[m, e]):
                return False
    return True


@njit(cache=True)
def novelty(counts: np.ndarray, n_primitives: int) -> np.ndarray:  # pragma: no cover
    """exp(-c(s')) per agent and s', c = recorded primitive transitions into s' (``counts``
    ``[n, S, A, S]``); returns ``[n, S]``."""
    n, S = counts.shape[0], counts.shape[1]
    out = np.empty((n, S))
    for b in range(n):
        for s2 in range(S):
            arrivals = 0.0
            for s in range(S):
                for a in range(n_primitives):
                    arrivals += counts[b, s, a, s2]
            out[b, s2] = np.exp(-arrivals)
    return out


@njit(cache=True)
def solve_agents(
    p: np.ndarray,  # [n, S, A, S]
    d: np.ndarray,  # [n, S, A, S]
    r: np.ndarray,  # [n, S, A, S, T] tracked rewards
    z: np.ndarray,  # [n, S, A, S, T] tracked terminations
    novelty: np.ndarray,  # [n, S] reward for arriving in s' (REWARD_FROM_NOVELTY)
    per_call: np.ndarray,  # [n, S, A] reward per state and action (REWARD_PER_CALL)
    reward_source: np.ndarray,  # [M] tracked column, or -1 novelty, -2 per call
    termination_source: np.ndarray,  # [M] tracked column, or -1 (NEVER_TERMINATES)
    rate: np.ndarray,  # [M] bool, reward paid per primitive step
    optimistic: np.ndarray,  # [M] bool, an untried primitive is worth 1 and terminates
    allowed: np.ndarray,  # [M, A] bool, each module's action set
    start_policy: np.ndarray,  # [n, M, S] int64 (read when use_start)
    use_start: bool,
    n_primitives: int,
    gamma: float,
    max_iterations: int,
    tie: float,
    q_out: np.ndarray,  # [n, M, S, A]
    policy_out: np.ndarray,  # [n, M, S] int64
    iterations_out: np.ndarray,  # [n, M] int64
    converged_out: np.ndarray,  # [n, M] bool
) -> None:  # pragma: no cover - compiled
    """Solve every module of every agent; results go into the ``*_out`` arrays.

    The initial policy is ``start_policy`` or greedy on the one-step reward.
    """
    n, S, A, _ = p.shape
    M = allowed.shape[0]
    P = n_primitives
    SA = S * A
    entry_next = np.empty(SA * S, dtype=np.int64)
    row_start = np.empty(SA + 1, dtype=np.int64)
    continuation = np.empty((M, SA * S))  # module-major: each module's loops read a row
    R = np.empty((SA, M))
    system = np.empty((S, S + 1))  # [I - T_pi | R_pi]
    V = np.empty(S)
    Q = np.empty(SA)
    policy = np.empty(S, dtype=np.int64)
    log_gamma = np.log(gamma) if gamma > 0.0 else 0.0
    inverse_gamma = 1.0 / gamma if gamma > 0.0 else 0.0
    inverse_rest = 1.0 / (1.0 - gamma)  # gamma < 1 (AgentConfig checks it)
    for b in range(n):
        # The supported entries, row by row, and each module's terms on them.
        R[:, :] = 0.0
        E = 0
        for s in range(S):
            for a in range(A):
                sa = s * A + a
                row_start[sa] = E
                p_sa, d_sa, r_sa, z_sa = p[b, s, a], d[b, s, a], r[b, s, a], z[b, s, a]
                for s2 in range(S):
                    pv = p_sa[s2]
                    if pv <= 0.0:
                        continue
                    dv = d_sa[s2]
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
                            reward = r_sa[s2, source]
                        elif source == -1:  # REWARD_FROM_NOVELTY
                            reward = arrival
                        else:  # REWARD_PER_CALL
                            reward = call
                        scale = rate_scale if rate[m] else delayed
                        R[sa, m] += pv * scale * reward
                        ending = termination_source[m]
                        continuation[m, E] = step * (1.0 - z_sa[s2, ending]) \
                            if ending >= 0 else step  # NEVER_TERMINATES
                    entry_next[E] = s2
                    E += 1
                if a < P and row_start[sa] == E:
                    for m in range(M):
                        if optimistic[m]:
                            R[sa, m] = 1.0  # an untried primitive: a step to a new state
        row_start[SA] = E
        if not _finite(R, continuation, E):
            raise FloatingPointError("the module terms are not finite: the model's rewards, "
                                     "terminations or the progress hold non-finite values")
        # Policy iteration, module by module.
        for m in range(M):
            kept_on = continuation[m]
            for s in range(S):
                if use_start:
                    policy[s] = start_policy[b, m, s]
                else:
                    best, choice = -np.inf, 0
                    for a in range(A):
                        if allowed[m, a] and R[s * A + a, m] > best:
                            best, choice = R[s * A + a, m], a
                    policy[s] = choice
            for sa in range(SA):
                Q[sa] = R[sa, m]
            done = False
            count = 0
            while count < max_iterations:
                system[:, :] = 0.0
                for s in range(S):
                    system[s, s] = 1.0
                    sa = s * A + policy[s]
                    system[s, S] = R[sa, m]
                    for e in range(row_start[sa], row_start[sa + 1]):
                        system[s, entry_next[e]] -= kept_on[e]
                _solve_system(system, V)
                for sa in range(SA):
                    value = R[sa, m]
                    for e in range(row_start[sa], row_start[sa + 1]):
                        value += kept_on[e] * V[entry_next[e]]
                    Q[sa] = value
                count += 1
                stable = True
                for s in range(S):
                    best, choice = -np.inf, -1
                    for a in range(A):
                        if allowed[m, a] and Q[s * A + a] > best:
                            best, choice = Q[s * A + a], a
                    keep = policy[s]
                    kept = Q[s * A + keep] if allowed[m, keep] else -np.inf
                    if not kept >= best - tie:
                        policy[s] = choice
                        stable = False
                if stable:
                    done = True
                    break
            for s in range(S):
                policy_out[b, m, s] = policy[s]
                for a in range(A):
                    q_out[b, m, s, a] = Q[s * A + a]
            iterations_out[b, m] = count
            converged_out[b, m] = done
