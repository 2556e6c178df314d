"""The model's per-sample updates (paper Eq. 1; docs/design.md#model-updates), in time order, one
agent at a time, on the compact layout of :mod:`tactile_rl.kernels.sparse_rows` (``model``).
The samples are the tuple ``(state, action, next_state, duration, reward, termination,
failure, valid)`` of arrays ``[n, N]`` (``[n, N, M]`` per module); ``weights`` is
``(w_p, w_d, w_r, w_z, w_f, w_o)``."""

from __future__ import annotations

from numba import njit

from tactile_rl.kernels import sparse_rows
from tactile_rl.kernels.cache_guard import drop_stale_caches
from tactile_rl.kernels.sparse_rows import COUNT, D, P, entry


@njit(cache=True)
def apply_samples(model, samples, weights, n_actions, resume):  # pragma: no cover - compiled
    """Apply each agent's valid samples from ``resume[b]`` on, in place. An agent whose pool
    has no room for a new entry stops there, before touching the sample; ``resume[b]`` then
    says where it stopped (N when done) and the function returns False: the caller repacks
    the pool into a larger one and calls again."""
    row_start, row_len, _, _, _, values = model
    state, action, next_state, duration, reward, termination, failure, valid = samples
    w_p, w_d, w_r, w_z, w_f, w_o = weights
    n, N = state.shape
    M = reward.shape[-1]
    r0, z0, dq0 = 3, 3 + M, 3 + 3 * M
    complete = True
    for b in range(n):
        for t in range(resume[b], N):
            if not valid[b, t]:
                continue
            s, a, s2 = state[b, t], action[b, t], next_state[b, t]
            sa = s * n_actions + a
            at = entry(model, b, sa, s2, True)
            if at == -2:
                resume[b] = t
                complete = False
                break
            start, length = row_start[b, sa], row_len[b, sa]
            row = values[b, start:start + length]  # a view: updated in place
            values[b, at, COUNT] += 1.0
            first = True
            for i in range(length):
                if row[i, P] != 0.0:
                    first = False
            new_entry = values[b, at, P] == 0.0
            # p: the first sample of (s, a) sets a one-hot; later ones add w_p and rescale.
            values[b, at, P] += 1.0 if first else w_p
            total = 0.0
            for i in range(length):
                total += row[i, P]
            for i in range(length):
                row[i, P] /= total
            # d: set by the first sample of an entry, then Eq. 1 with w_d.
            v_d = duration[b, t]
            if new_entry:
                values[b, at, D] = v_d
            else:
                values[b, at, D] += w_d * (v_d - values[b, at, D])
            for j in range(M):
                # r_j, z_j: Eq. 1 from 0 for every observation, the first included.
                values[b, at, r0 + j] += w_r * (reward[b, t, j] - values[b, at, r0 + j])
                values[b, at, z0 + j] += w_z * (termination[b, t, j] - values[b, at, z0 + j])
                # A tau_z ending: -w_f on r_j(s, a, s'') for every supported s''.
                if failure[b, t, j]:
                    for i in range(length):
                        if row[i, P] > 0.0:
                            row[i, r0 + j] -= w_f
            # Pruning of the row that changed: entries with p < w_o leave the support (the
            # entry stays: its count, and q, are kept).
            pruned = False
            for i in range(length):
                if 0.0 < row[i, P] < w_o:
                    pruned = True
            if pruned:
                for i in range(length):
                    if 0.0 < row[i, P] < w_o:
                        row[i, P] = 0.0
                        row[i, D] = 0.0
                        for j in range(M):
                            row[i, r0 + j] = 0.0
                            row[i, z0 + j] = 0.0
                            row[i, dq0 + j] = 0.0  # dq lives on the support only
                total = 0.0
                for i in range(length):
                    total += row[i, P]
                for i in range(length):
                    row[i, P] /= total
        else:
            resume[b] = N
    return complete


drop_stale_caches(__file__, [sparse_rows.__file__], [apply_samples])
