"""The model's per-sample updates (paper Eq. 1; docs/design.md#model-updates), in time order, one
agent at a time. The arrays are the model's buffers as ``[n, S, A, S]`` (counts, p, d) and
``[n, S, A, S, M]`` (r, z, dq: transition-major); the samples are ``[n, N]`` (``[n, N, M]``
per module)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def apply_samples(
    counts: np.ndarray, p: np.ndarray, d: np.ndarray, r: np.ndarray, z: np.ndarray,
    dq: np.ndarray,
    state: np.ndarray, action: np.ndarray, next_state: np.ndarray, duration: np.ndarray,
    reward: np.ndarray, termination: np.ndarray, failure: np.ndarray, valid: np.ndarray,
    w_p: float, w_d: float, w_r: float, w_z: float, w_f: float, w_o: float,
) -> None:  # pragma: no cover - compiled
    """Apply every valid sample to the buffers, in place."""
    n, N = state.shape
    S = p.shape[1]
    M = r.shape[-1]
    for b in range(n):
        for t in range(N):
            if not valid[b, t]:
                continue
            s, a, s2 = state[b, t], action[b, t], next_state[b, t]
            counts[b, s, a, s2] += 1.0
            row = p[b, s, a]  # a view: updated in place
            first = True
            for x in range(S):
                if row[x] != 0.0:
                    first = False
            new_entry = row[s2] == 0.0
            # p: the first sample of (s, a) sets a one-hot; later ones add w_p and rescale.
            row[s2] += 1.0 if first else w_p
            total = row.sum()
            for x in range(S):
                row[x] /= total
            # d: set by the first sample of an entry, then Eq. 1 with w_d.
            v_d = duration[b, t]
            if new_entry:
                d[b, s, a, s2] = v_d
            else:
                d[b, s, a, s2] += w_d * (v_d - d[b, s, a, s2])
            for j in range(M):
                # r_j, z_j: Eq. 1 from 0 for every observation, the first included.
                r[b, s, a, s2, j] += w_r * (reward[b, t, j] - r[b, s, a, s2, j])
                z[b, s, a, s2, j] += w_z * (termination[b, t, j] - z[b, s, a, s2, j])
                # A tau_z ending: -w_f on r_j(s, a, s'') for every supported s''.
                if failure[b, t, j]:
                    for x in range(S):
                        if row[x] > 0.0:
                            r[b, s, a, x, j] -= w_f
            # Pruning of the row that changed: entries with p < w_o leave the support.
            pruned = False
            for x in range(S):
                if 0.0 < row[x] < w_o:
                    pruned = True
            if pruned:
                for x in range(S):
                    if 0.0 < row[x] < w_o:
                        row[x] = 0.0
                        d[b, s, a, x] = 0.0
                        for j in range(M):
                            r[b, s, a, x, j] = 0.0
                            z[b, s, a, x, j] = 0.0
                            dq[b, s, a, x, j] = 0.0  # dq lives on the support only
                total = row.sum()
                for x in range(S):
                    row[x] /= total


@njit(cache=True)
def tried_actions(counts: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``[n, S, A]`` bool: the (s, a) with at least one recorded transition (``counts``
    ``[n, S, A, S]``)."""
    n, S, A, _ = counts.shape
    out = np.zeros((n, S, A), dtype=np.bool_)
    for b in range(n):
        for s in range(S):
            for a in range(A):
                for s2 in range(S):
                    if counts[b, s, a, s2] > 0.0:
                        out[b, s, a] = True
                        break
    return out
