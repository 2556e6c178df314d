"""A tabular world's step, equal-division binning, and a whole episode of both, compiled.

A *tabular world* (:class:`tactile_rl.agent.tabular_world.TabularWorld`) is a finite world
given by tables: from state s under primitive a, outcome j (next state ``next_state[s, a, j]``)
is the first whose cumulative probability ``cumulative[s, a, j]`` exceeds a uniform draw; the
reading is the new state, except with probability ``noise`` a uniform draw among the states;
arriving in s' pays ``reward[s']``. Each step takes three uniforms from the member's stream:
the outcome, whether the reading is noisy, and the noisy reading.

:func:`run_episode` is the engine's episode (:meth:`tactile_rl.agent.engine.EpisodeRunner.run`)
for such a world, with the abstractor's online classification done by equal division: the
same call-stack kernels (:mod:`tactile_rl.kernels.call_stack`) in the same order, without a
return to Python between steps.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tactile_rl.kernels import call_stack
from tactile_rl.kernels.cache_guard import drop_stale_caches

DRAWS_PER_STEP = 3
"""Uniforms one member of a tabular world takes per step."""


@njit(cache=True)
def tabular_step(next_table, cumulative, reward_table, noise, state, action, uniforms, position,
                 next_state, reading, reward):  # pragma: no cover - compiled
    """One primitive per member: ``state`` ``[B]`` becomes ``next_state``; ``reading`` and
    ``reward`` get the step's observation and external reward."""
    n_states = next_table.shape[0]
    n_outcomes = next_table.shape[2]
    for b in range(state.shape[0]):
        s, a = state[b], action[b]
        i = position[b]
        u_outcome, u_noisy, u_reading = uniforms[b, i], uniforms[b, i + 1], uniforms[b, i + 2]
        position[b] = i + DRAWS_PER_STEP
        j = 0
        while j < n_outcomes - 1 and not u_outcome < cumulative[s, a, j]:
            j += 1
        s2 = next_table[s, a, j]
        next_state[b] = s2
        reading[b] = call_stack._pick(u_reading, n_states) if u_noisy < noise else s2
        reward[b] = reward_table[s2]
        state[b] = s2


@njit(cache=True)
def equal_division(values, low, high, seen, n_clusters, out):  # pragma: no cover - compiled
    """Cluster ``floor((x - low) k / (high - low + 1))`` of each value clipped into
    ``[low, high]`` (0 before anything was seen), all arrays ``[n]``."""
    for i in range(values.shape[0]):
        if not seen[i]:
            out[i] = 0
            continue
        x = min(max(values[i], low[i]), high[i])
        cluster = int(np.floor((x - low[i]) * n_clusters / (high[i] - low[i] + 1.0)))
        out[i] = min(max(cluster, 0), n_clusters - 1)


@njit(cache=True)
def equal_division_update(values, low, high, seen):  # pragma: no cover - compiled
    """Grow each member's range ``[low, high]`` (``[n]``) with its values ``[n, T]``."""
    for i in range(values.shape[0]):
        if values.shape[1] == 0:
            continue
        smallest, largest = values[i, 0], values[i, 0]
        for t in range(1, values.shape[1]):
            smallest = min(smallest, values[i, t])
            largest = max(largest, values[i, t])
        if seen[i]:
            low[i] = min(low[i], smallest)
            high[i] = max(high[i], largest)
        else:
            low[i], high[i] = smallest, largest
        seen[i] = True


@njit(cache=True)
def run_episode(setup, acting, streams, frames, primitive, world, abstraction, samples,
                call_log, logs, totals, hit):  # pragma: no cover - compiled
    """tau_e steps of B agents in B members of a tabular world, from a reset of every member:
    decide, step, classify the reading (``n_clusters`` 0: no abstractor, cluster -1), and the
    episode's step rules (:func:`tactile_rl.kernels.call_stack.step_end`: observe, the
    totals, and :func:`~tactile_rl.kernels.call_stack.restart` of the top module, from a
    reset, where it ended); then cut the calls still running. The streams must hold the
    episode's uniforms (the caller reserves them).

    Args:
        setup: ``(rules, tracked, tau_e, top_module)``.
        acting, streams, frames, samples, call_log, logs: the call-stack kernels' tuples
            (:mod:`tactile_rl.kernels.call_stack`).
        primitive: ``[B]`` each agent's chosen primitive (scratch).
        world: ``(next_table, cumulative, reward_table, noise, start_state, uniforms,
            position, state)``: the tables and the members' streams and states.
        abstraction: ``(low, high, seen, n_clusters)``: the equal division.
        totals: ``(readings [B, tau_e], valid [B, tau_e], external_reward [B], goals [B])``,
            filled.
        hit: ``[k]`` scratch for the clusters a step produced.
    """
    rules, tracked, tau_e, _ = setup
    next_table, cumulative, reward_table, noise, start_state, world_uniforms, \
        world_position, world_state = world
    low, high, seen, n_clusters = abstraction
    reading_log, valid_log, external_reward, goals = totals
    tried = acting[3]
    B = primitive.shape[0]
    next_state = np.empty(B, dtype=np.int64)
    reading = np.empty(B, dtype=np.int64)
    reward = np.empty(B)
    cluster = np.full(B, -1, dtype=np.int64)
    valid = np.ones(B, dtype=np.bool_)
    terminated = np.zeros(B, dtype=np.bool_)  # a tabular world has no terminal states
    as_float = np.empty(B)
    start = np.full(B, start_state, dtype=np.int64)
    scratch = (np.empty(B, dtype=np.bool_), hit, np.empty(B, dtype=np.int64))
    step = (primitive, next_state, cluster, reward, terminated, valid, next_state)
    world_state[:] = start
    call_stack.restart(setup, np.arange(B), start, frames)
    for t in range(tau_e):
        call_stack.decide(rules, acting, streams, frames, primitive)
        tabular_step(next_table, cumulative, reward_table, noise, world_state, primitive,
                     world_uniforms, world_position, next_state, reading, reward)
        if n_clusters > 0:
            for b in range(B):
                as_float[b] = reading[b]
            equal_division(as_float, low, high, seen, n_clusters, cluster)
        reading_log[:, t] = reading
        n_ended = call_stack.step_end(setup, t, step, tried, frames, samples, call_log, logs,
                                      (valid_log, external_reward, goals), scratch)
        if n_ended > 0:
            ended = scratch[2][:n_ended]
            for i in range(n_ended):
                world_state[ended[i]] = start_state  # the world's reset
            call_stack.restart(setup, ended, start[:n_ended], frames)
    call_stack.finish(rules, tracked, tried, frames, samples, call_log)


drop_stale_caches(__file__, [call_stack.__file__], [run_episode, tabular_step])
