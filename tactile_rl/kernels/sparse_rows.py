"""The augmented model's compact layout: its entries, row by row (docs/design.md#sparse-model).

An agent's model holds an entry for every (s, a, s') it has observed. The entries of one
(s, a) row lie together in a pool, sorted by s', in a block with room to grow (CSR with
slack); every tracked quantity of an entry is one row of ``values``, so an entry's counts,
p, d and per-module r, z, q, dq are neighbours in memory. The model is the tuple

``(row_start, row_len, row_cap, used, successor, values)``:

* ``row_start``, ``row_len``, ``row_cap``: int64 ``[n, S * A]``, each row's block in the pool,
  its entries and its room;
* ``used``: int64 ``[n]``, how much of each agent's pool the blocks take;
* ``successor``: int64 ``[n, C]``, each entry's s';
* ``values``: float64 ``[n, C, W]``, its quantities in the columns below.

Memory is O(entries + S * A) per agent. A row that fills moves to the pool's end with twice
the room; a pool that fills is repacked into a larger one (:func:`repack`), which the caller
allocates. Reading the entries row by row in s' order gives the sums of the dense layout bit
for bit: the dense sums only add zeros besides.
"""

from __future__ import annotations

import numpy as np
from numba import njit

COUNT, P, D = 0, 1, 2
"""Columns of ``values``: the raw count c, the probability p and the duration d; then the
per-module blocks (:func:`columns`)."""
FIRST_ROOM = 2
"""The room a row gets with its first entry."""


def width(n_modules: int) -> int:
    """Columns of ``values`` for ``n_modules`` tracked modules."""
    return 3 + 4 * n_modules


def columns(n_modules: int) -> tuple[int, int, int, int]:
    """First columns of the r, z, q and dq blocks (``n_modules`` columns each)."""
    return 3, 3 + n_modules, 3 + 2 * n_modules, 3 + 3 * n_modules


@njit(cache=True)
def entry(model, b, sa, s2, create):  # pragma: no cover - compiled
    """The pool index of agent b's entry (sa, s2); if absent and ``create``, a new entry of
    zeros (-1 when absent and not created, -2 when the pool has no room for it)."""
    row_start, row_len, row_cap, used, successor, values = model
    start, length = row_start[b, sa], row_len[b, sa]
    at = length
    for i in range(length):
        here = successor[b, start + i]
        if here == s2:
            return start + i
        if here > s2:
            at = i
            break
    if not create:
        return -1
    if length == row_cap[b, sa]:  # move the row to the pool's end with twice the room
        room = FIRST_ROOM if length == 0 else 2 * length
        if used[b] + room > successor.shape[1]:
            return -2
        new = used[b]
        for i in range(length):
            successor[b, new + i] = successor[b, start + i]
            values[b, new + i, :] = values[b, start + i, :]
        used[b] += room
        row_start[b, sa], row_cap[b, sa] = new, room
        start = new
    for i in range(length, at, -1):
        successor[b, start + i] = successor[b, start + i - 1]
        values[b, start + i, :] = values[b, start + i - 1, :]
    successor[b, start + at] = s2
    values[b, start + at, :] = 0.0
    row_len[b, sa] = length + 1
    return start + at


@njit(cache=True)
def live_room(model):  # pragma: no cover - compiled
    """The largest room any agent's rows take together (what a repacked pool needs)."""
    _, _, row_cap, _, _, _ = model
    most = 0
    for b in range(row_cap.shape[0]):
        total = 0
        for sa in range(row_cap.shape[1]):
            total += row_cap[b, sa]
        most = max(most, total)
    return most


@njit(cache=True)
def repack(model, successor_out, values_out):  # pragma: no cover - compiled
    """Copy every row into the (larger) pool ``successor_out``/``values_out`` in row order,
    each with its room, dropping the blocks that rows left; updates ``row_start``/``used``."""
    row_start, row_len, row_cap, used, successor, values = model
    for b in range(row_start.shape[0]):
        at = 0
        for sa in range(row_start.shape[1]):
            start = row_start[b, sa]
            for i in range(row_len[b, sa]):
                successor_out[b, at + i] = successor[b, start + i]
                values_out[b, at + i, :] = values[b, start + i, :]
            row_start[b, sa] = at
            at += row_cap[b, sa]
        used[b] = at


@njit(cache=True)
def to_dense(model, column, out):  # pragma: no cover - compiled
    """Scatter column ``column`` of every entry into ``out`` ``[n, S, A, S]`` (zeros
    elsewhere)."""
    row_start, row_len, _, _, successor, values = model
    n, S, A, _ = out.shape
    out[...] = 0.0
    for b in range(n):
        for s in range(S):
            for a in range(A):
                sa = s * A + a
                start = row_start[b, sa]
                for i in range(row_len[b, sa]):
                    out[b, s, a, successor[b, start + i]] = values[b, start + i, column]


@njit(cache=True)
def count_entries(model):  # pragma: no cover - compiled
    """``[n]``: each agent's entries."""
    _, row_len, _, _, _, _ = model
    out = np.zeros(row_len.shape[0], dtype=np.int64)
    for b in range(row_len.shape[0]):
        for sa in range(row_len.shape[1]):
            out[b] += row_len[b, sa]
    return out


@njit(cache=True)
def rows_with(model, n_states, column):  # pragma: no cover - compiled
    """``[n, S, A]`` bool: the (s, a) with an entry whose ``column`` is positive (``COUNT``:
    a recorded transition; ``P``: a supported one)."""
    row_start, row_len, _, _, _, values = model
    n, SA = row_len.shape
    A = SA // n_states
    out = np.zeros((n, n_states, A), dtype=np.bool_)
    for b in range(n):
        for sa in range(SA):
            start = row_start[b, sa]
            for i in range(row_len[b, sa]):
                if values[b, start + i, column] > 0.0:
                    out[b, sa // A, sa % A] = True
                    break
    return out


@njit(cache=True)
def arrivals(model, n_states, n_actions_counted, out):  # pragma: no cover - compiled
    """``out`` ``[n, S]``: recorded transitions into each s' through the actions below
    ``n_actions_counted`` (every action: the action count)."""
    row_start, row_len, _, _, successor, values = model
    n, SA = row_len.shape
    A = SA // n_states
    out[...] = 0.0
    for b in range(n):
        for sa in range(SA):
            if sa % A >= n_actions_counted:
                continue
            start = row_start[b, sa]
            for i in range(row_len[b, sa]):
                out[b, successor[b, start + i]] += values[b, start + i, COUNT]
