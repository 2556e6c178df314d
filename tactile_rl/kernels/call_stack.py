"""The call-stack rules (docs/design.md#call-stack), compiled, for B agents in lockstep.

Every rule of the modules' execution is written here once; :mod:`tactile_rl.agent.engine`
owns the arrays and the loop over time steps and calls these kernels, one agent at a time
inside each (a single agent is B = 1):

* :func:`decide`: each agent's top module decides, epsilon-greedy (section 2.1.3), calling
  modules in the same time step, until every agent has chosen a primitive;
* :func:`observe`: record each agent's primitive step (a sample, the events of every frame
  on the stack), then end the frames whose condition holds (:func:`_unwind`);
* :func:`finish`: cut the calls still running at the episode end (no failure penalty);
* :func:`push_top`: start the top module (episode start, or a restart after it ended).

The episode's loop over time steps has its rules here too, once, for the compiled tabular
episode (:func:`tactile_rl.kernels.tabular_episode.run_episode`) and the engine's step-wise
path (:class:`tactile_rl.agent.engine.EpisodeRunner`) alike: after every world step
:func:`step_end` (the goal test, :func:`observe`, the episode's totals, the agents whose top
module ended), then :func:`restart` of those agents from their reset state; at the end
:func:`finish`.

The arrays that travel together are tuples (numba passes them as one value):

* ``frames``: the call stacks, ``(module, calling, start, steps, last, goal, external,
  clusters, random_call, depth, blocked, state)``: arrays ``[B, D]`` (D = k + 2: the top
  module, the explorer and every inSkill can be on a stack at once, since a module on the
  stack is never available; ``clusters`` ``[B, D, k]``), ``depth`` ``[B]``, ``blocked``
  ``[B, A]`` (the actions on the stack) and ``state`` ``[B]`` (each agent's current state);
* ``samples``: ``(state, action, next_state, duration, reward, termination, failure,
  count)``, arrays ``[B, N]`` (``[B, N, tracked]`` per module) filled in time order, as the
  model's update reads them, ``count`` ``[B]``;
* ``calls``: the call log ``(calls [B, C, 4], n_calls [B])``;
* ``logs``: per step ``(visited, actions, clusters, in_drawn_call)``, each ``[B, tau_e]``;
* ``acting``: ``(epsilon, tie, q [B, M, S, A], tried [B, S, A], allowed [M, A])``;
* ``streams``: ``(uniforms [B, U], position [B])``: each agent reads uniforms in [0, 1) from
  its own row, starting at its position; the engine makes sure enough are there before each
  :func:`decide`;
* ``setup``: ``(rules, tracked [M], tau_e, top_module)``, the episode's fixed inputs;
* ``step``: a world step, ``(action, next_state, cluster, reward, terminated, valid,
  next_start)``, each ``[B]``;
* ``totals``: ``(valid [B, tau_e], external_reward [B], goals [B])``, the episode record's;
* ``scratch``: ``(reached [B] bool, hit [k] bool, ended [B] int64)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

OWN, TAU_Z, CUT = 0, 1, 2
"""How a call ended (the call log's last column)."""

# Columns of the integer parameter vector ``rules``.
R_PRIMITIVES, R_K, R_TAU_Z, R_CUTS, R_SHARE, R_EPS_PRIMITIVES, R_PROGRESSOR, \
    R_GOAL_ON_TERMINATION = range(8)
N_RULES = 8


@njit(cache=True)
def goals_reached(rules, reward, terminated, out):  # pragma: no cover - compiled
    """Whether each agent's step reached an exSkill's goal (``out`` ``[B]`` bool): a
    positive external reward, or, with ``R_GOAL_ON_TERMINATION`` (a task on an env's own
    reward and termination), the env's own terminal flag."""
    for b in range(reward.shape[0]):
        if rules[R_GOAL_ON_TERMINATION] != 0:
            out[b] = terminated[b]
        else:
            out[b] = reward[b] > 0.0


@njit(cache=True)
def _pick(u: float, n: int) -> int:  # pragma: no cover - compiled
    """A uniform draw from ``range(n)`` given ``u`` in [0, 1): ``floor(u n)``."""
    value = int(u * n)
    return n - 1 if value > n - 1 else value


@njit(cache=True)
def _push(b, new_module, action, drawn, frames):  # pragma: no cover - compiled
    module, calling, start, steps, last, goal, external, clusters, random_call, depth, \
        blocked, state = frames
    d = depth[b]
    if d >= module.shape[1]:
        raise RuntimeError("call stack deeper than k + 2: a module was called twice")
    module[b, d] = new_module
    calling[b, d] = action
    start[b, d] = state[b]
    steps[b, d] = 0
    last[b, d] = -1
    goal[b, d] = False
    external[b, d] = 0.0
    clusters[b, d, :] = False
    random_call[b, d] = drawn
    depth[b] = d + 1
    if action >= 0:
        blocked[b, action] = True


@njit(cache=True)
def push_top(rows, top_module, frames):  # pragma: no cover - compiled
    """Start ``top_module`` on the (empty) stacks of agents ``rows``."""
    depth = frames[9]
    for i in range(rows.shape[0]):
        b = rows[i]
        if depth[b] != 0:
            raise RuntimeError("the top module starts on an empty call stack only")
        _push(b, top_module, -1, False, frames)


@njit(cache=True)
def decide(rules, acting, streams, frames, primitive_out):  # pragma: no cover - compiled
    """Every agent decides until it has a primitive (section 2.1.3, docs/design.md#epsilon-greedy).

    With probability epsilon an action untried in s (no recorded transition from (s, a)) among
    the available ones, or uniformly among the available ones when none is untried; with
    ``epsilon_actions = primitives`` only the available primitives are drawn from (a module
    without primitives, the progressor, draws among its calls). Otherwise argmax Q over the
    available actions, ties broken by a uniform draw. A drawn or chosen module is called: it
    is pushed, marked as drawn by epsilon or not, and decides in turn in the same time step.
    """
    epsilon, tie, q, tried, allowed = acting
    uniforms, position = streams
    module, depth, blocked, state = frames[0], frames[9], frames[10], frames[11]
    P = rules[R_PRIMITIVES]
    eps_primitives = rules[R_EPS_PRIMITIVES] != 0
    B, A = blocked.shape
    for b in range(B):
        busy = blocked[b]  # rows of the agent's arrays, indexed by action below
        draws = uniforms[b]
        while True:
            top = depth[b] - 1
            m = module[b, top]
            s = state[b]
            can = allowed[m]
            untried = tried[b, s]
            values = q[b, m, s]
            u = draws[position[b]]
            position[b] += 1
            choice = -1
            drawn = u < epsilon
            if drawn:
                only_primitives = False
                if eps_primitives:
                    for a in range(P):
                        if can[a] and not busy[a]:
                            only_primitives = True
                            break
                n_pool, n_untried = 0, 0
                for a in range(A):
                    if can[a] and not busy[a] and (a < P or not only_primitives):
                        n_pool += 1
                        if not untried[a]:
                            n_untried += 1
                use_untried = n_untried > 0
                n = n_untried if use_untried else n_pool
                target = _pick(draws[position[b]], n)
                position[b] += 1
                for a in range(A):
                    if can[a] and not busy[a] and (a < P or not only_primitives):
                        if use_untried and untried[a]:
                            continue
                        if target == 0:
                            choice = a
                            break
                        target -= 1
            else:
                best = -np.inf
                for a in range(A):
                    if can[a] and not busy[a] and values[a] > best:
                        best = values[a]
                n = 0
                for a in range(A):
                    if can[a] and not busy[a] and values[a] >= best - tie:
                        n += 1
                target = 0
                if n > 1:
                    target = _pick(draws[position[b]], n)
                    position[b] += 1
                for a in range(A):
                    if can[a] and not busy[a] and values[a] >= best - tie:
                        if target == 0:
                            choice = a
                            break
                        target -= 1
            if choice < 0:
                raise RuntimeError("a module had no available action")
            if choice < P:
                primitive_out[b] = choice
                break
            _push(b, choice - P, choice, drawn, frames)


@njit(cache=True)
def _add_sample(b, transition, hit, external_reward, reached, maker, rules,
                samples):  # pragma: no cover - compiled
    """Append one sample (docs/design.md#samples), ``transition = (s, a, s', duration)``,
    that module ``maker`` chose; returns its index.

    Tracked columns: the k inSkills (reward and termination 1 if the transition produced
    their cluster), then the exSkills (the external reward collected; termination 1 if the
    goal was reached). With ``share_external_reward`` (section 3.2.3) a maker that is an
    inSkill also earns the external reward in its own reward column.
    """
    sample_s, sample_a, sample_s2, sample_d, sample_r, sample_z, _, count = samples
    s, a, s2, duration = transition
    k = rules[R_K]
    i = count[b]
    if i >= sample_s.shape[1]:
        raise RuntimeError("more samples in an episode than the engine's bound")
    sample_s[b, i], sample_a[b, i], sample_s2[b, i] = s, a, s2
    sample_d[b, i] = duration
    rewards, terminations = sample_r[b, i], sample_z[b, i]
    for j in range(k):
        value = 1.0 if hit[j] else 0.0
        rewards[j] = value
        terminations[j] = value
    for j in range(k, rewards.shape[0]):
        rewards[j] = external_reward
        terminations[j] = 1.0 if reached else 0.0
    if rules[R_SHARE] != 0 and maker < k:
        rewards[maker] += external_reward
    count[b] = i + 1
    return i


@njit(cache=True)
def _termination(b, f, rules, frames):  # pragma: no cover - compiled
    """How frame f of agent b ends now (OWN, TAU_Z), or -1 if it goes on."""
    module, steps, goal, clusters = frames[0], frames[3], frames[5], frames[7]
    k = rules[R_K]
    m = module[b, f]
    if m == rules[R_PROGRESSOR]:
        return -1  # the progressor runs until the episode ends
    if m < k and clusters[b, f, m]:
        return OWN  # an inSkill's cluster occurred
    if m >= k + 2 and goal[b, f]:
        return OWN  # an exSkill's goal was reached
    if steps[b, f] >= rules[R_TAU_Z]:
        return TAU_Z
    return -1


@njit(cache=True)
def _end_call(b, how, rules, tracked, tried, frames, samples,
              call_log):  # pragma: no cover - compiled
    """Pop agent b's top frame: a tau_z failure on its last (s, a), then its call sample."""
    module, calling, start, steps, last, goal, external, clusters, _, depth, blocked, \
        state = frames
    sample_fail = samples[6]
    calls, n_calls = call_log
    top = depth[b] - 1
    m = module[b, top]
    column = tracked[m]
    if how == TAU_Z and column >= 0 and last[b, top] >= 0:
        sample_fail[b, last[b, top], column] = True  # -w_f on the module's last (s, a)
    depth[b] = top
    if top == 0:
        return  # the top module has no caller
    action = calling[b, top]
    blocked[b, action] = False
    caller = module[b, top - 1]
    index = _add_sample(b, (start[b, top], action, state[b], float(steps[b, top])),
                        clusters[b, top], external[b, top], goal[b, top], caller, rules,
                        samples)
    last[b, top - 1] = index
    tried[b, start[b, top], action] = True
    c = n_calls[b]
    if c < calls.shape[1]:
        calls[b, c, 0] = caller
        calls[b, c, 1] = m
        calls[b, c, 2] = steps[b, top]
        calls[b, c, 3] = how
        n_calls[b] = c + 1


@njit(cache=True)
def observe(rules, tracked, t, step, tried, frames, samples, call_log, logs,
            hit):  # pragma: no cover - compiled
    """Record every agent's primitive step ``t``, ``step = (action, next_state, cluster,
    reward, reached, valid)`` (``reached``: :func:`goals_reached` of the step), then end the
    frames whose condition holds.

    A step whose sensor window was lost (``valid`` False) still takes its time on every
    frame and moves the state, but produces no cluster and no sample of its own; the top
    frame's last (s, a) is then unknown, so a tau_z ending right after it penalises nothing.
    """
    action, next_state, cluster, reward, reached, valid = step
    module, steps, last, goal, external, clusters, random_call, depth, state = \
        frames[0], frames[3], frames[4], frames[5], frames[6], frames[7], frames[8], \
        frames[9], frames[11]
    visited, actions, cluster_log, in_drawn_call = logs
    k = rules[R_K]
    B = depth.shape[0]
    for b in range(B):
        s, a, s2 = state[b], action[b], next_state[b]
        top = depth[b] - 1
        c = cluster[b] if valid[b] else -1
        r = reward[b]
        if valid[b]:
            hit[:] = False
            if c >= 0:
                hit[c] = True
            tried[b, s, a] = True
            last[b, top] = _add_sample(b, (s, a, s2, 1.0), hit, r, reached[b], module[b, top],
                                       rules, samples)
        else:  # the top frame's last (s, a) has no sample: a tau_z ending penalises none
            last[b, top] = -1
        drawn = False
        for f in range(depth[b]):
            steps[b, f] += 1
            if 0 <= c < k:
                clusters[b, f, c] = True
            external[b, f] += r
            goal[b, f] = goal[b, f] or reached[b]
            drawn = drawn or random_call[b, f]
        in_drawn_call[b, t] = drawn
        state[b] = s2
        visited[b, t] = s2
        actions[b, t] = a
        cluster_log[b, t] = c
        _unwind(b, rules, tracked, tried, frames, samples, call_log)


@njit(cache=True)
def _unwind(b, rules, tracked, tried, frames, samples, call_log):  # pragma: no cover - compiled
    """End frames from the top down while their condition holds (docs/design.md#call-stack). In the
    literal reading (``caller_cuts_callee``) the lowest frame whose condition holds ends first,
    cutting every frame above it."""
    depth = frames[9]
    if rules[R_CUTS] != 0:
        for f in range(depth[b]):
            how = _termination(b, f, rules, frames)
            if how >= 0:
                while depth[b] > f + 1:
                    _end_call(b, CUT, rules, tracked, tried, frames, samples, call_log)
                _end_call(b, how, rules, tracked, tried, frames, samples, call_log)
                break
    while depth[b] > 0:
        how = _termination(b, depth[b] - 1, rules, frames)
        if how < 0:
            return
        _end_call(b, how, rules, tracked, tried, frames, samples, call_log)


@njit(cache=True)
def finish(rules, tracked, tried, frames, samples, call_log):  # pragma: no cover - compiled
    """Cut every call still running at the episode end: each gets its sample, no penalty."""
    depth = frames[9]
    for b in range(depth.shape[0]):
        while depth[b] > 1:
            _end_call(b, CUT, rules, tracked, tried, frames, samples, call_log)


@njit(cache=True)
def step_end(setup, t, step, tried, frames, samples, call_log, logs, totals,
             scratch):  # pragma: no cover - compiled
    """What follows every agent's primitive step ``t`` of the world (``step``, see the module
    docstring): the goal test (:func:`goals_reached`), :func:`observe`, the step's valid flag
    and the totals (external reward, goals reached); each agent then goes on from its
    ``next_start`` (the world's reset where its own episode ended, else its new state).
    Returns how many agents' top module ended with steps of the episode left: they are
    ``scratch[2][:n]``, to :func:`restart` from their world's reset."""
    rules, tracked, tau_e, _ = setup
    action, next_state, cluster, reward, terminated, valid, next_start = step
    reached, hit, ended = scratch
    valid_log, external_reward, goals = totals
    depth, state = frames[9], frames[11]
    goals_reached(rules, reward, terminated, reached)
    observe(rules, tracked, t, (action, next_state, cluster, reward, reached, valid), tried,
            frames, samples, call_log, logs, hit)
    n_ended = 0
    for b in range(depth.shape[0]):
        state[b] = next_start[b]
        valid_log[b, t] = valid[b]
        external_reward[b] += reward[b]
        if reached[b]:
            goals[b] += 1
        if depth[b] == 0 and t + 1 < tau_e:  # the top module ended: it starts again
            ended[n_ended] = b
            n_ended += 1
    return n_ended


@njit(cache=True)
def restart(setup, rows, start, frames):  # pragma: no cover - compiled
    """Start the top module again for agents ``rows`` whose worlds were reset to ``start``
    ``[len(rows)]``."""
    state = frames[11]
    for i in range(rows.shape[0]):
        state[rows[i]] = start[i]
    push_top(rows, setup[3], frames)
