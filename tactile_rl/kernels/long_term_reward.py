"""The model's long-term reward update and the modules' progress, one agent at a time
(docs/design.md#progress; paper Eq. 10, the ``max``/``mean`` forms and the ``per-state`` form).

Arrays are flattened over (s, a, s'): ``p`` ``[n, F]``, ``r``/``q``/``dq`` ``[n, F, M]`` with
``F = S * A * S`` (the model's transition-major layout); an entry (s, a, s') is supported
where ``p > 0``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

PROGRESS_FORMS = ("max", "sum", "mean", "per-state")
"""The progress forms, in the order of :func:`progress`'s ``form`` code."""


@njit(cache=True)
def _supported(p: np.ndarray, b: int, out: np.ndarray) -> int:  # pragma: no cover - compiled
    """Write agent ``b``'s supported flat entries into ``out`` in order; return how many."""
    count = 0
    for f in range(p.shape[1]):
        if p[b, f] > 0.0:
            out[count] = f
            count += 1
    return count


@njit(cache=True)
def update_long_term_reward(p: np.ndarray, r: np.ndarray, q: np.ndarray, dq: np.ndarray,
                            w_q: float, n_states: int, form: int,
                            out: np.ndarray) -> None:  # pragma: no cover - compiled
    """On the support: ``q_j <- (1 - w_q) q_j + w_q r_j`` and ``dq_j = q_new - q_old``, in
    place (outside the support q and dq are left as they are: dq is 0 there); then each
    module's progress into ``out`` as :func:`progress` computes it, agent by agent while its
    entries are still in the cache."""
    n, F, M = r.shape
    entries = np.empty(F, dtype=np.int64)
    change, best, total = np.empty(M), np.empty(M), np.empty(M)
    states = np.empty((n_states, M))
    for b in range(n):
        E = _supported(p, b, entries)
        for e in range(E):
            f = entries[e]
            for j in range(M):
                old = q[b, f, j]
                new = (1.0 - w_q) * old + w_q * r[b, f, j]
                q[b, f, j] = new
                dq[b, f, j] = new - old
        _agent_progress(p, dq, b, entries, E, n_states, form, change, best, total, states,
                        out)


@njit(cache=True)
def progress(p: np.ndarray, dq: np.ndarray, n_states: int, form: int,
             out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Each module's progress into ``out`` ``[n, M]``.

    Per (s, a): ``c(s, a) = sum_s' |p(s'|s, a) dq_j(s, a, s')|``; then ``form`` 0 (max): the
    largest c; 1 (sum, Eq. 10): the sum of all c; 2 (mean): the sum over the supported (s, a);
    3 (per-state): the largest r_j(s) of :func:`state_progress` (the skills are stable when it
    is below r_x for every j).
    """
    n, F, M = dq.shape
    entries = np.empty(F, dtype=np.int64)
    change, best, total = np.empty(M), np.empty(M), np.empty(M)
    states = np.empty((n_states, M))
    for b in range(n):
        E = _supported(p, b, entries)
        _agent_progress(p, dq, b, entries, E, n_states, form, change, best, total, states,
                        out)


@njit(cache=True)
def state_progress(p: np.ndarray, dq: np.ndarray, n_states: int,
                   out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Each module's progress per state into ``out`` ``[n, S, M]``: the ``per-state`` form
    ``r_j(s) = sum_{a, s'} |p(s'|s, a) dq_j(s, a, s')|`` (at most ``|A| w_q`` for rewards in
    [0, 1]); the progressor's reward for calling inSkill j in state s."""
    n, F, _ = dq.shape
    entries = np.empty(F, dtype=np.int64)
    for b in range(n):
        E = _supported(p, b, entries)
        _agent_state_progress(p, dq, b, entries, E, n_states, out[b])


@njit(cache=True)
def _agent_state_progress(p: np.ndarray, dq: np.ndarray, b: int, entries: np.ndarray, E: int,
                          S: int, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Agent ``b``'s r_j(s) of every module into ``out`` ``[S, M]``, from its ``E`` supported
    entries (flat index f = (s A + a) S + s')."""
    M = dq.shape[-1]
    AS = p.shape[1] // S  # A * S
    out[:, :] = 0.0
    for e in range(E):
        f = entries[e]
        s = f // AS
        for j in range(M):
            out[s, j] += abs(p[b, f] * dq[b, f, j])


@njit(cache=True)
def _agent_progress(p: np.ndarray, dq: np.ndarray, b: int, entries: np.ndarray, E: int,
                    S: int, form: int, change: np.ndarray, best: np.ndarray,
                    total: np.ndarray, states: np.ndarray,
                    out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Agent ``b``'s progress of every module into ``out[b]``, from its ``E`` sorted supported
    entries (``change``, ``best``, ``total``: scratch of one value per module; ``states``:
    scratch ``[S, M]`` for the per-state form)."""
    M = dq.shape[-1]
    if form == 3:
        _agent_state_progress(p, dq, b, entries, E, S, states)
        for j in range(M):
            largest = 0.0
            for s in range(S):
                largest = max(largest, states[s, j])
            out[b, j] = largest
        return
    change[:], best[:], total[:] = 0.0, 0.0, 0.0
    tried, last = 0, -1  # supported (s, a) rows
    for e in range(E):
        f = entries[e]
        if f // S != last:
            last = f // S
            tried += 1
        for j in range(M):
            change[j] += abs(p[b, f] * dq[b, f, j])
        if e + 1 == E or entries[e + 1] // S != f // S:  # the row (s, a) ends
            for j in range(M):
                best[j] = max(best[j], change[j])
                total[j] += change[j]
                change[j] = 0.0
    for j in range(M):
        if form == 0:
            out[b, j] = best[j]
        elif form == 1:
            out[b, j] = total[j]
        else:
            out[b, j] = total[j] / max(tried, 1)
