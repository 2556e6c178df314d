"""The execution engine for B independent agents in lockstep (DESIGN 2.1-2.2, vectorised).

It follows the rules of :class:`tactile_rl.agent.engine.EpisodeRunner` exactly (atomic calls,
a caller checks its own condition when the call returns, tau_z with ``-w_f`` on the ending
module's last (s, a), a decision in the same step after a return, a restart when the top
module ends, epsilon-greedy with untried actions first and uniform ties) with every agent's
call stack held as arrays ``[B, depth]``. Every agent takes one primitive per time step, so
the loop over steps is shared; within a step, agents that call a module decide again while
the others wait. With the same random streams an agent's episode is the one the single-agent
engine gives (tested), so the batch is only a faster way to run many.

Not covered: the literal reading in which a caller cuts its callee (use the single-agent
engine for it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from tactile_rl.abstractors import Abstractor
from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.agent.streams import UniformStreams, pick

TIE = 1e-12  # the single-agent engine's tolerance for equal Q-values


class BatchWorld(Protocol):
    """B worlds stepped together (e.g. :class:`envs.chain_walk_batch.ChainWalkBatch`)."""

    def reset(self, rows: np.ndarray) -> np.ndarray:
        """Reset worlds ``rows``; their new states."""

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One primitive per world: ``(state, sensor, external_reward)``, each ``[B]``."""


@dataclass
class BatchRecord:
    """One episode of every agent. Samples are ``[B, N]`` with ``count[b]`` valid each."""

    state: np.ndarray
    action: np.ndarray
    next_state: np.ndarray
    duration: np.ndarray
    reward: np.ndarray  # [B, N, tracked]
    termination: np.ndarray
    failure: np.ndarray
    count: np.ndarray  # [B]
    visited: np.ndarray  # [B, tau_e] the state after every primitive step
    actions: np.ndarray  # [B, tau_e] the primitive taken at every step
    external_reward: np.ndarray  # [B]
    goals: np.ndarray  # [B] steps with external reward

    def samples(self) -> dict[str, torch.Tensor]:
        """The model's input (``valid`` marks each agent's samples)."""
        n = int(self.count.max(initial=0))
        valid = np.arange(n)[None, :] < self.count[:, None]
        return {"state": torch.from_numpy(self.state[:, :n]),
                "action": torch.from_numpy(self.action[:, :n]),
                "next_state": torch.from_numpy(self.next_state[:, :n]),
                "duration": torch.from_numpy(self.duration[:, :n]),
                "reward": torch.from_numpy(self.reward[:, :n]),
                "termination": torch.from_numpy(self.termination[:, :n]),
                "failure": torch.from_numpy(self.failure[:, :n]),
                "valid": torch.from_numpy(valid)}


def nth_true(mask: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The column of the ``n``-th (0-based) True of each row of ``mask``."""
    return np.argmax(np.cumsum(mask, axis=1) > n[:, None], axis=1)


class BatchedEpisodeRunner:
    """Runs one episode of B agents against B worlds."""

    def __init__(self, layout: ModuleLayout, config: AgentConfig, size: int) -> None:
        if config.caller_cuts_callee:
            raise ValueError("the batched engine runs atomic calls (DESIGN 2.1); the literal "
                             "reading (caller_cuts_callee) needs the single-agent engine")
        self.layout, self.config, self.size = layout, config, size
        self.allowed = layout.static_actions().numpy()  # [modules, actions]
        self.depth_limit = layout.k + 2  # the top module, the explorer and every inSkill
        tracked = np.full(layout.n_modules, -1)
        for module in range(layout.n_modules):
            column = layout.tracked_column(module)
            tracked[module] = -1 if column is None else column
        self.tracked = tracked
        self.calls_made = 0  # module calls over the runner's lifetime

    # ------------------------------------------------------------- episode
    def run(self, world: BatchWorld, top_module: int, q: np.ndarray, tried: np.ndarray,
            epsilon: float, streams: UniformStreams, abstractor: Abstractor | None,
            start: np.ndarray) -> BatchRecord:
        """tau_e primitive steps of every agent, started by ``top_module`` in ``start``.

        Args:
            q: ``[B, modules, S, A]`` the current Q-values.
            tried: ``[B, S, A]`` bool; updated in place with this episode's tries.
            streams: the agents' decision streams.
            start: ``[B]`` the worlds' states after their reset.
        """
        B, layout, config = self.size, self.layout, self.config
        k, tau_e, D = layout.k, config.tau_e, self.depth_limit
        self.q, self.tried, self.epsilon, self.streams = q, tried, epsilon, streams
        self.top = top_module
        # The call stacks.
        self.module = np.zeros((B, D), dtype=np.int64)
        self.calling = np.full((B, D), -1, dtype=np.int64)  # the action that called it
        self.start_state = np.zeros((B, D), dtype=np.int64)
        self.steps = np.zeros((B, D), dtype=np.int64)
        self.clusters = np.zeros((B, D, max(k, 1)), dtype=bool)
        self.external = np.zeros((B, D))
        self.goal = np.zeros((B, D), dtype=bool)
        self.last = np.full((B, D), -1, dtype=np.int64)  # sample of the frame's last (s, a)
        self.depth = np.zeros(B, dtype=np.int64)
        self.blocked = np.zeros((B, layout.n_actions), dtype=bool)  # actions of stacked modules
        # The episode's samples.
        capacity = tau_e * (k + 3) + 4
        n_tracked = layout.n_tracked
        self.s = np.zeros((B, capacity), dtype=np.int64)
        self.a = np.zeros((B, capacity), dtype=np.int64)
        self.s2 = np.zeros((B, capacity), dtype=np.int64)
        self.d = np.zeros((B, capacity))
        self.r = np.zeros((B, capacity, n_tracked))
        self.z = np.zeros((B, capacity, n_tracked))
        self.fail = np.zeros((B, capacity, n_tracked), dtype=bool)
        self.count = np.zeros(B, dtype=np.int64)
        visited = np.zeros((B, tau_e), dtype=np.int64)
        actions = np.zeros((B, tau_e), dtype=np.int64)
        external_reward, goals = np.zeros(B), np.zeros(B, dtype=np.int64)
        everyone = np.arange(B)
        self.state = start.astype(np.int64).copy()
        self._push(everyone, np.full(B, top_module), np.full(B, -1))
        for t in range(tau_e):
            action = self._decide()
            next_state, sensor, reward = world.step(action)
            cluster = (np.full(B, -1) if abstractor is None
                       else abstractor(torch.from_numpy(sensor)).numpy())
            self._observe(action, next_state, cluster, reward)
            visited[:, t], actions[:, t] = next_state, action
            external_reward += reward
            goals += reward > 0.0
            ended = np.flatnonzero(self.depth == 0)
            if ended.size and t + 1 < tau_e:  # the top module ended: start it again
                self.state[ended] = world.reset(ended)
                self._push(ended, np.full(ended.size, top_module), np.full(ended.size, -1))
        while True:  # cut the calls still running (no failure penalty)
            cut = np.flatnonzero(self.depth > 1)
            if cut.size == 0:
                break
            self._end_calls(cut, np.zeros(cut.size, dtype=bool))
        return BatchRecord(self.s, self.a, self.s2, self.d, self.r, self.z, self.fail,
                           self.count, visited, actions, external_reward, goals)

    # ----------------------------------------------------------- decisions
    def _decide(self) -> np.ndarray:
        """Every agent decides, calling modules in the same time step, until a primitive."""
        P = self.layout.n_primitives
        primitive = np.zeros(self.size, dtype=np.int64)
        rows = np.arange(self.size)
        while rows.size:
            action = self._choose(rows)
            is_primitive = action < P
            primitive[rows[is_primitive]] = action[is_primitive]
            rows, action = rows[~is_primitive], action[~is_primitive]
            self._push(rows, action - P, action)
            self.calls_made += rows.size
        return primitive

    def _choose(self, rows: np.ndarray) -> np.ndarray:
        """epsilon-greedy over each top module's available actions (section 2.1.3)."""
        top = self.depth[rows] - 1
        module = self.module[rows, top]
        state = self.state[rows]
        available = self.allowed[module] & ~self.blocked[rows]
        action = np.zeros(rows.size, dtype=np.int64)
        explore = self.streams.take(rows) < self.epsilon
        e = np.flatnonzero(explore)
        if e.size:
            pool = available[e]
            untried = pool & ~self.tried[rows[e], state[e]]
            pool = np.where(untried.any(axis=1, keepdims=True), untried, pool)
            n = pool.sum(axis=1)
            action[e] = nth_true(pool, pick(self.streams.take(rows[e]), n))
        g = np.flatnonzero(~explore)
        if g.size:
            values = np.where(available[g], self.q[rows[g], module[g], state[g]], -np.inf)
            best = available[g] & (values >= values.max(axis=1, keepdims=True) - TIE)
            n = best.sum(axis=1)
            choice = np.zeros(g.size, dtype=np.int64)
            tie = np.flatnonzero(n > 1)
            if tie.size:
                choice[tie] = pick(self.streams.take(rows[g][tie]), n[tie])
            action[g] = nth_true(best, choice)
        return action

    def _push(self, rows: np.ndarray, module: np.ndarray, calling: np.ndarray) -> None:
        d = self.depth[rows]
        if rows.size and d.max() >= self.depth_limit:
            raise RuntimeError("call stack deeper than k + 2: a module was called twice")
        self.module[rows, d] = module
        self.calling[rows, d] = calling
        self.start_state[rows, d] = self.state[rows]
        self.steps[rows, d] = 0
        self.clusters[rows, d] = False
        self.external[rows, d] = 0.0
        self.goal[rows, d] = False
        self.last[rows, d] = -1
        self.depth[rows] += 1
        called = calling >= 0
        self.blocked[rows[called], calling[called]] = True

    # ------------------------------------------------------------- samples
    def _add_samples(self, rows: np.ndarray, s: np.ndarray, a: np.ndarray, s2: np.ndarray,
                     duration: np.ndarray, hit: np.ndarray, external: np.ndarray,
                     goal: np.ndarray) -> np.ndarray:
        """One sample per agent in ``rows``; ``hit`` ``[rows, k]`` the clusters of the
        transition. Returns the samples' indices."""
        k = self.layout.k
        index = self.count[rows]
        if index.size and index.max() >= self.s.shape[1]:
            raise RuntimeError("more samples in an episode than the engine's bound")
        self.s[rows, index], self.a[rows, index], self.s2[rows, index] = s, a, s2
        self.d[rows, index] = duration
        self.r[rows, index, :k] = hit[:, :k]
        self.r[rows, index, k:] = external[:, None]
        self.z[rows, index, :k] = hit[:, :k]
        self.z[rows, index, k:] = goal[:, None]
        self.count[rows] += 1
        return index

    def _observe(self, action: np.ndarray, next_state: np.ndarray, cluster: np.ndarray,
                 reward: np.ndarray) -> None:
        """Record every agent's primitive step, then end the frames whose condition holds."""
        B, k = self.size, self.layout.k
        everyone = np.arange(B)
        goal = reward > 0.0
        hit = np.zeros((B, max(k, 1)), dtype=bool)
        seen = cluster >= 0
        hit[everyone[seen], cluster[seen]] = True
        self.tried[everyone, self.state, action] = True
        index = self._add_samples(everyone, self.state, action, next_state, np.ones(B), hit,
                                  reward, goal)
        self.last[everyone, self.depth - 1] = index
        on_stack = np.arange(self.depth_limit)[None, :] < self.depth[:, None]  # [B, D]
        self.steps += on_stack
        self.clusters |= on_stack[:, :, None] & hit[:, None, :]
        self.external += on_stack * reward[:, None]
        self.goal |= on_stack & goal[:, None]
        self.state = next_state.astype(np.int64).copy()
        self._unwind()

    def _unwind(self) -> None:
        """Terminate top frames while their condition holds (DESIGN 2.1)."""
        layout, k = self.layout, self.layout.k
        while True:
            rows = np.flatnonzero(self.depth > 0)
            top = self.depth[rows] - 1
            module = self.module[rows, top]
            own = np.zeros(rows.size, dtype=bool)
            inskill = np.flatnonzero(module < k)
            own[inskill] = self.clusters[rows[inskill], top[inskill], module[inskill]]
            ex_skill = np.flatnonzero(module >= k + 2)
            own[ex_skill] = self.goal[rows[ex_skill], top[ex_skill]]
            timed_out = (~own & (module != layout.progressor)
                         & (self.steps[rows, top] >= self.config.tau_z))
            ending = own | timed_out
            if not ending.any():
                return
            self._end_calls(rows[ending], timed_out[ending])

    def _end_calls(self, rows: np.ndarray, tau_z: np.ndarray) -> None:
        """Pop the top frame of each agent in ``rows``, recording its call sample and, for a
        tau_z ending of an inSkill or exSkill, the failure on its last (s, a)."""
        top = self.depth[rows] - 1
        module = self.module[rows, top]
        column = self.tracked[module]
        fails = np.flatnonzero(tau_z & (column >= 0) & (self.last[rows, top] >= 0))
        self.fail[rows[fails], self.last[rows[fails], top[fails]], column[fails]] = True
        self.depth[rows] -= 1
        has_caller = np.flatnonzero(top > 0)
        rows, top = rows[has_caller], top[has_caller]
        if rows.size == 0:
            return
        action = self.calling[rows, top]
        self.blocked[rows, action] = False
        start = self.start_state[rows, top]
        index = self._add_samples(rows, start, action, self.state[rows],
                                  self.steps[rows, top].astype(np.float64),
                                  self.clusters[rows, top], self.external[rows, top],
                                  self.goal[rows, top])
        self.last[rows, top - 1] = index
        self.tried[rows, start, action] = True
