"""The model's long-term reward update and the modules' progress, one agent at a time
(docs/design.md#progress; paper Eq. 10, the ``max``/``mean`` forms and the ``per-state`` form).

The model is the compact layout of :mod:`tactile_rl.kernels.sparse_rows`; an entry is
supported where ``p > 0``. Rows are read in (s, a) order and each row's entries in s' order,
the order of the flat (s, a, s') index.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tactile_rl.kernels import sparse_rows
from tactile_rl.kernels.cache_guard import drop_stale_caches
from tactile_rl.kernels.sparse_rows import P

PROGRESS_FORMS = ("max", "sum", "mean", "per-state")
"""The progress forms, in the order of :func:`progress`'s ``form`` code."""


@njit(cache=True)
def update_long_term_reward(model, w_q, n_states, form, out):  # pragma: no cover - compiled
    """On the support: ``q_j <- (1 - w_q) q_j + w_q r_j`` and ``dq_j = q_new - q_old``, in
    place (outside the support q and dq are left as they are: dq is 0 there); then each
    module's progress into ``out`` ``[n, M]`` as :func:`progress` computes it."""
    row_start, row_len, _, _, _, values = model
    M = out.shape[1]
    r0, q0, dq0 = 3, 3 + 2 * M, 3 + 3 * M
    for b in range(row_start.shape[0]):
        for sa in range(row_start.shape[1]):
            start = row_start[b, sa]
            for e in range(start, start + row_len[b, sa]):
                if values[b, e, P] > 0.0:
                    for j in range(M):
                        old = values[b, e, q0 + j]
                        new = (1.0 - w_q) * old + w_q * values[b, e, r0 + j]
                        values[b, e, q0 + j] = new
                        values[b, e, dq0 + j] = new - old
    progress(model, n_states, form, out)


@njit(cache=True)
def progress(model, n_states, form, out):  # pragma: no cover - compiled
    """Each module's progress into ``out`` ``[n, M]``.

    Per (s, a): ``c(s, a) = sum_s' |p(s'|s, a) dq_j(s, a, s')|``; then ``form`` 0 (max): the
    largest c; 1 (sum, Eq. 10): the sum of all c; 2 (mean): the sum over the supported (s, a);
    3 (per-state): the largest r_j(s) of :func:`state_progress` (the skills are stable when it
    is below r_x for every j).
    """
    row_start, row_len, _, _, _, values = model
    n, M = out.shape
    dq0 = 3 + 3 * M
    if form == 3:
        states = np.empty((n, n_states, M))
        state_progress(model, states)
        for b in range(n):
            for j in range(M):
                largest = 0.0
                for s in range(n_states):
                    largest = max(largest, states[b, s, j])
                out[b, j] = largest
        return
    change, best, total = np.empty(M), np.empty(M), np.empty(M)
    for b in range(n):
        best[:], total[:] = 0.0, 0.0
        tried = 0  # supported (s, a) rows
        for sa in range(row_start.shape[1]):
            start = row_start[b, sa]
            change[:] = 0.0
            supported = False
            for e in range(start, start + row_len[b, sa]):
                p = values[b, e, P]
                if p > 0.0:
                    supported = True
                    for j in range(M):
                        change[j] += abs(p * values[b, e, dq0 + j])
            if supported:
                tried += 1
                for j in range(M):
                    best[j] = max(best[j], change[j])
                    total[j] += change[j]
        for j in range(M):
            if form == 0:
                out[b, j] = best[j]
            elif form == 1:
                out[b, j] = total[j]
            else:
                out[b, j] = total[j] / max(tried, 1)


@njit(cache=True)
def state_progress(model, out):  # pragma: no cover - compiled
    """Each module's progress per state into ``out`` ``[n, S, M]``: the ``per-state`` form
    ``r_j(s) = sum_{a, s'} |p(s'|s, a) dq_j(s, a, s')|`` (at most ``|A| w_q`` for rewards in
    [0, 1]); the progressor's reward for calling inSkill j in state s."""
    row_start, row_len, _, _, _, values = model
    n, S, M = out.shape
    A = row_start.shape[1] // S
    dq0 = 3 + 3 * M
    out[...] = 0.0
    for b in range(n):
        for sa in range(row_start.shape[1]):
            s = sa // A
            start = row_start[b, sa]
            for e in range(start, start + row_len[b, sa]):
                p = values[b, e, P]
                if p > 0.0:
                    for j in range(M):
                        out[b, s, j] += abs(p * values[b, e, dq0 + j])


drop_stale_caches(__file__, [sparse_rows.__file__],
                  [update_long_term_reward, progress, state_progress])
