"""The execution engine: B agents' modules calling modules through call stacks, in lockstep.

The rules (docs/design.md#call-stack) are written once, compiled, in
:mod:`tactile_rl.kernels.call_stack`:

* A module on the call stack is never available (no direct or indirect recursion).
* Calls are atomic: after each primitive step only the module on top checks its own
  termination; when it returns, its caller checks its own condition on the events of the
  whole call (or its tau_z) and may terminate in turn. No caller cuts a callee (the literal
  reading, ``caller_cuts_callee``, is selectable).
* A caller that continues decides again in the same time step (a call costs no step).
* A tau_z ending is a failure for inSkills and exSkills: their last (s, a) gets ``-w_f``.
* Every primitive step gives a sample; every call gives one with its duration and events,
  calls cut by the episode end included (without a failure penalty).
* A sample's maker is the module that chose its action: the top of the stack for a primitive
  step, the caller for a call. With ``share_external_reward`` (the task phase, section 3.2.3)
  a maker that is an inSkill gets the sample's external reward added to its reward column.
* epsilon-greedy with untried actions first; ``epsilon_actions`` says what epsilon draws from.

This module owns the arrays and the loop over time steps: every agent takes one primitive per
step, the B worlds are stepped together (:class:`tactile_rl.agent.world.World`), and each
step's sensor observation is classified online by the abstractor. A single agent is B = 1.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.layout import ModuleLayout, allowed_actions
from tactile_rl.agent.streams import UniformStreams
from tactile_rl.agent.tabular_world import TabularWorld
from tactile_rl.agent.world import World, WorldStep
from tactile_rl.kernels import call_stack as kernel
from tactile_rl.kernels import tabular_episode
from tactile_rl.kernels.tabular_episode import DRAWS_PER_STEP

ACTING_TIE_TOLERANCE = 1e-12
"""Acting's tie: the greedy choice draws uniformly (from the agent's seeded stream) among the
available actions whose Q-value is within this of the best. It is not policy improvement's
:data:`tactile_rl.lspi.common.IMPROVEMENT_TIE_TOLERANCE`: improvement keeps an incumbent
and must absorb the linear solve's rounding to end, while here every value within the
tolerance takes part in a draw, so a wider one would draw among actions the solve does rank
(and would change which draws every seeded run consumes)."""

SAMPLE_ORDER = ("state", "action", "next_state", "duration", "reward", "termination",
                "failure", "valid")
"""The keys of :meth:`EpisodeRecord.samples`, in the order of ``sample_arrays``."""

CALL_ENDING_NAMES = {kernel.OWN: "own", kernel.TAU_Z: "tau_z", kernel.CUT: "cut"}
"""Names of the ways a call ends, as the call log records them."""


@dataclass
class AgentEpisode:
    """One agent's episode in plain Python values (metrics, figures)."""

    start_state: int  # the state the episode started in
    visited: list[int]  # the state after every primitive step
    actions: list[int]  # the primitive taken at every step
    clusters: list[int]  # the abstractor's output at every step (-1: none)
    calls: list[tuple[int, int, int, str]]
    """(caller module, called module, duration, how it ended) for every call."""
    external_reward: float
    goals: int
    lost_windows: int  # steps whose sensor observation was unusable
    steps_in_drawn_calls: int  # steps taken inside a module call that epsilon drew


@dataclass
class EpisodeRecord:
    """One episode of every agent. Samples are ``[B, N]`` with ``count[b]`` valid each."""

    state: np.ndarray
    action: np.ndarray
    next_state: np.ndarray
    duration: np.ndarray
    reward: np.ndarray  # [B, N, tracked]
    termination: np.ndarray
    failure: np.ndarray
    count: np.ndarray  # [B]
    visited: np.ndarray  # [B, tau_e]
    actions: np.ndarray  # [B, tau_e]
    clusters: np.ndarray  # [B, tau_e]
    valid: np.ndarray  # [B, tau_e] the step's sensor observation was usable
    in_drawn_call: np.ndarray  # [B, tau_e] the step ran inside an epsilon-drawn call
    calls: np.ndarray  # [B, C, 4]
    n_calls: np.ndarray  # [B]
    external_reward: np.ndarray  # [B]
    goals: np.ndarray  # [B] steps with external reward
    learn: Tensor | None  # [B, tau_e, ...] what the abstractor learns from
    start_state: np.ndarray  # [B] the state each agent's episode started in

    @property
    def size(self) -> int:
        return int(self.count.shape[0])

    def sample_arrays(self) -> tuple[np.ndarray, ...]:
        """The samples as :meth:`AugmentedMarkovModel.update_arrays` takes them (in
        ``SAMPLE_ORDER``)."""
        n = int(self.count.max(initial=0))
        valid = np.arange(n)[None, :] < self.count[:, None]
        return (self.state[:, :n], self.action[:, :n], self.next_state[:, :n],
                self.duration[:, :n], self.reward[:, :n], self.termination[:, :n],
                self.failure[:, :n], valid)

    def sample_log(self) -> tuple[np.ndarray, ...]:
        """The sample arrays the call-stack kernels fill, their ``samples`` tuple."""
        return (self.state, self.action, self.next_state, self.duration, self.reward,
                self.termination, self.failure, self.count)

    def totals(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(valid, external_reward, goals)``, the kernels' episode totals."""
        return self.valid, self.external_reward, self.goals

    def call_log(self) -> tuple[np.ndarray, np.ndarray]:
        """``(calls, n_calls)``, the kernels' call log."""
        return self.calls, self.n_calls

    def step_logs(self) -> tuple[np.ndarray, ...]:
        """``(visited, actions, clusters, in_drawn_call)``, the kernels' per-step logs."""
        return self.visited, self.actions, self.clusters, self.in_drawn_call

    def samples(self) -> dict[str, Tensor]:
        """The model's input as tensors (``valid`` marks each agent's samples)."""
        return {key: torch.from_numpy(array)
                for key, array in zip(SAMPLE_ORDER, self.sample_arrays(), strict=True)}

    def agent(self, b: int) -> AgentEpisode:
        """Agent ``b``'s episode as plain values."""
        calls = [(int(c[0]), int(c[1]), int(c[2]), CALL_ENDING_NAMES[int(c[3])])
                 for c in self.calls[b, : self.n_calls[b]]]
        return AgentEpisode(
            start_state=int(self.start_state[b]), visited=self.visited[b].tolist(),
            actions=self.actions[b].tolist(),
            clusters=self.clusters[b].tolist(), calls=calls,
            external_reward=float(self.external_reward[b]), goals=int(self.goals[b]),
            lost_windows=int((~self.valid[b]).sum()),
            steps_in_drawn_calls=int(self.in_drawn_call[b].sum()))


Classifier = Callable[[Tensor], Tensor]
"""Sensor observations ``[B, ...]`` -> cluster indices ``[B]`` (the abstractor's forward)."""


def _compiled(world: World) -> bool:
    """Whether ``world`` is a tabular world with the tabular dynamics (a subclass that
    overrides ``step`` or ``reset`` is stepped through them, in Python)."""
    kind = type(world)
    return (isinstance(world, TabularWorld) and kind.step is TabularWorld.step
            and kind.reset is TabularWorld.reset)


def _bins(classify: Classifier | None, sensor_key: str, learn_key: str | None) -> bool:
    """Whether the compiled episode of a tabular world can serve this abstractor and these
    keys: no abstractor or an equal division (``bins``) classifying the ``sensor`` reading,
    learning from ``state`` or ``sensor``."""
    return (sensor_key == "sensor" and (learn_key or sensor_key) in ("state", "sensor")
            and (classify is None or hasattr(classify, "bins")))


def _binning(classify: Classifier | None,
             members: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int] | None:
    """An equal division's ``(low, high, seen, n_clusters)`` when it holds one range per
    agent: the step-wise path then bins each step's reading with the compiled kernel its
    forward calls, without torch's module call (as :func:`_bins` lets the compiled episode
    do). None otherwise."""
    bins = getattr(classify, "bins", None)
    if bins is None or math.prod(getattr(classify, "batch_shape", ())) != members:
        return None
    low, high, seen = bins(members)
    return low, high, seen, int(classify.num_clusters)  # type: ignore[union-attr]


class EpisodeRunner:
    """Runs episodes of B agents against a :class:`World` of B members.

    Args:
        layout: module and action indices.
        config: the agent's parameters (every field is honoured; see the module docstring).
        size: B.
    """

    def __init__(self, layout: ModuleLayout, config: AgentConfig, size: int) -> None:
        if size < 1:
            raise ValueError(f"the engine needs at least one agent, got {size}")
        self.layout, self.config, self.size = layout, config, size
        self.allowed = allowed_actions(layout)  # [M, A]
        self.depth_limit = layout.k + 2  # the top module, the explorer and every inSkill
        self.tracked = np.array([-1 if (c := layout.tracked_column(m)) is None else c
                                 for m in range(layout.n_modules)], dtype=np.int64)
        self.rules = np.zeros(kernel.N_RULES, dtype=np.int64)
        self.rules[kernel.R_PRIMITIVES] = layout.n_primitives
        self.rules[kernel.R_K] = layout.k
        self.rules[kernel.R_TAU_Z] = config.tau_z
        self.rules[kernel.R_CUTS] = int(config.caller_cuts_callee)
        self.rules[kernel.R_SHARE] = int(config.share_external_reward)
        self.rules[kernel.R_EPS_PRIMITIVES] = int(config.epsilon_actions == "primitives")
        self.rules[kernel.R_PROGRESSOR] = layout.progressor
        self.rules[kernel.R_GOAL_ON_TERMINATION] = int(config.ex_skill_goal == "termination")
        self.draws_per_decision = 2 * self.depth_limit  # at most two uniforms per decision
        self._all_valid = np.ones(size, dtype=np.bool_)  # a step's defaults (never written)
        self._no_terminal = np.zeros(size, dtype=np.bool_)
        self._make_stacks()

    def _stacks(self) -> None:
        """Empty the call stacks (a push initialises every field of its frame)."""
        self.depth[:] = 0
        self.blocked[:] = False

    def _make_stacks(self) -> None:
        """The call stacks' arrays, made once."""
        B, D, k = self.size, self.depth_limit, self.layout.k
        self.module = np.zeros((B, D), dtype=np.int64)
        self.calling = np.full((B, D), -1, dtype=np.int64)
        self.start = np.zeros((B, D), dtype=np.int64)
        self.steps = np.zeros((B, D), dtype=np.int64)
        self.last = np.full((B, D), -1, dtype=np.int64)
        self.goal = np.zeros((B, D), dtype=np.bool_)
        self.external = np.zeros((B, D))
        self.clusters = np.zeros((B, D, max(k, 1)), dtype=np.bool_)
        self.random_call = np.zeros((B, D), dtype=np.bool_)
        self.depth = np.zeros(B, dtype=np.int64)
        self.blocked = np.zeros((B, self.layout.n_actions), dtype=np.bool_)
        self.hit = np.zeros(max(k, 1), dtype=np.bool_)
        self.state = np.zeros(B, dtype=np.int64)
        self.primitive = np.zeros(B, dtype=np.int64)

    def _setup(self, top_module: int) -> tuple[np.ndarray, np.ndarray, int, int]:
        """The episode's fixed inputs, the kernels' ``setup``."""
        return self.rules, self.tracked, self.config.tau_e, top_module

    def _frames(self) -> tuple[np.ndarray, ...]:
        """The call stacks' arrays and the agents' states: the kernels' ``frames``
        (:mod:`tactile_rl.kernels.call_stack`)."""
        return (self.module, self.calling, self.start, self.steps, self.last, self.goal,
                self.external, self.clusters, self.random_call, self.depth, self.blocked,
                self.state)

    def run(self, world: World, top_module: int, q: np.ndarray, tried: np.ndarray,
            epsilon: float, streams: UniformStreams, classify: Classifier | None,
            sensor_key: str = "sensor", learn_key: str | None = None) -> EpisodeRecord:
        """tau_e primitive steps of every agent, started by ``top_module`` from a reset.

        Args:
            q: ``[B, M, S, A]`` the current Q-values.
            tried: ``[B, S, A]`` bool; updated in place with this episode's tries.
            streams: the agents' decision streams (one member per agent).
            classify: the abstractor (None without inSkills: every cluster is -1).
            sensor_key: the world observation the abstractor classifies at every step.
            learn_key: the observation the abstractor's update learns from (default: the
                sensor).
        """
        if world.batch_size != self.size:
            raise ValueError(f"the world steps {world.batch_size} members, the engine "
                             f"{self.size}")
        if _compiled(world) and _bins(classify, sensor_key, learn_key):
            assert isinstance(world, TabularWorld)
            return self._run_tabular(world, top_module, q, tried, epsilon, streams, classify,
                                     learn_key)
        everyone = np.arange(self.size)
        self.begin(top_module, q, tried, epsilon, streams, classify, world.reset(everyone).state,
                   sensor_key, learn_key)
        while not self.done:
            ended = self.observe(world.step(self.next_action()))
            if ended.size:  # the top module ended: start it again
                self.restart(ended, world.reset(ended).state)
        return self.finish()

    def _run_tabular(self, world: TabularWorld, top_module: int, q: np.ndarray,
                     tried: np.ndarray, epsilon: float, streams: UniformStreams,
                     classify: Classifier | None, learn_key: str | None) -> EpisodeRecord:
        """:meth:`run` for a tabular world, in one compiled call
        (:func:`tactile_rl.kernels.tabular_episode.run_episode`): the same kernels in the same
        order, the same draws, the same record."""
        B, tau_e, tables = self.size, self.config.tau_e, world.tables
        if len(streams) != B:
            raise ValueError(f"{len(streams)} decision streams for {B} agents")
        self._stacks()
        record = self._new_record(np.full(B, tables.start_state, dtype=np.int64))
        if classify is None:
            low = high = np.zeros(B)
            seen, n_clusters = np.zeros(B, dtype=np.bool_), 0
        else:
            low, high, seen = classify.bins(B)  # type: ignore[attr-defined]
            n_clusters = self.layout.k
        streams.reserve(tau_e * self.draws_per_decision)
        world.streams.reserve(tau_e * DRAWS_PER_STEP)
        readings = np.zeros((B, tau_e), dtype=np.int64)
        tabular_episode.run_episode(
            self._setup(top_module),
            (float(epsilon), ACTING_TIE_TOLERANCE, np.ascontiguousarray(q), tried, self.allowed),
            (streams.buffer, streams.position), self._frames(), self.primitive,
            (tables.next_state, tables.cumulative, tables.reward, float(tables.noise),
             int(tables.start_state), world.streams.buffer, world.streams.position,
             world.state),
            (low, high, seen, n_clusters), record.sample_log(), record.call_log(),
            record.step_logs(), (readings, *record.totals()), self.hit)
        learned = {"state": record.visited, "sensor": readings}[learn_key or "sensor"]
        record.learn = torch.from_numpy(learned.copy())
        return record

    # The same episode step by step, for loops the runner does not own (a TorchRL rollout).
    def begin(self, top_module: int, q: np.ndarray, tried: np.ndarray, epsilon: float,
              streams: UniformStreams, classify: Classifier | None, state: np.ndarray,
              sensor_key: str = "sensor", learn_key: str | None = None) -> None:
        """Start an episode of every agent in ``state`` ``[B]`` (see :meth:`run`)."""
        B = self.size
        if len(streams) != B:
            raise ValueError(f"{len(streams)} decision streams for {B} agents")
        self._stacks()
        self.record = self._new_record(state)
        self.q, self.tried, self.epsilon, self.streams = np.ascontiguousarray(q), tried, \
            float(epsilon), streams
        self.classify, self.sensor_key = classify, sensor_key
        self.bins = _binning(classify, B)
        self.learn_key = sensor_key if learn_key is None else learn_key
        self.learned: list[Tensor] = []
        self.setup, self.t = self._setup(top_module), 0
        self.pending = False
        self.scratch = (np.empty(B, dtype=np.bool_), self.hit, np.empty(B, dtype=np.int64))
        kernel.restart(self.setup, np.arange(B), np.asarray(state, dtype=np.int64).reshape(B),
                       self._frames())

    def _new_record(self, state: np.ndarray) -> EpisodeRecord:
        """An empty record for an episode of every agent starting in ``state`` ``[B]``."""
        B, k, tau_e = self.size, self.layout.k, self.config.tau_e
        capacity = tau_e * (k + 3) + 4
        n_tracked = self.layout.n_tracked
        return EpisodeRecord(
            state=np.zeros((B, capacity), dtype=np.int64),
            action=np.zeros((B, capacity), dtype=np.int64),
            next_state=np.zeros((B, capacity), dtype=np.int64),
            duration=np.zeros((B, capacity)),
            reward=np.zeros((B, capacity, n_tracked)),
            termination=np.zeros((B, capacity, n_tracked)),
            failure=np.zeros((B, capacity, n_tracked), dtype=np.bool_),
            count=np.zeros(B, dtype=np.int64),
            visited=np.zeros((B, tau_e), dtype=np.int64),
            actions=np.zeros((B, tau_e), dtype=np.int64),
            clusters=np.full((B, tau_e), -1, dtype=np.int64),
            valid=np.ones((B, tau_e), dtype=np.bool_),
            in_drawn_call=np.zeros((B, tau_e), dtype=np.bool_),
            calls=np.zeros((B, capacity, 4), dtype=np.int64),
            n_calls=np.zeros(B, dtype=np.int64),
            external_reward=np.zeros(B), goals=np.zeros(B, dtype=np.int64), learn=None,
            start_state=np.asarray(state, dtype=np.int64).copy())

    @property
    def done(self) -> bool:
        """Whether tau_e primitive steps have been taken."""
        return self.t >= self.config.tau_e

    def next_action(self) -> np.ndarray:
        """Every agent decides (calling modules in the same time step) until a primitive;
        returns the primitives ``[B]``."""
        if self.done:
            raise RuntimeError("the episode has had its tau_e steps")
        self.streams.reserve(self.draws_per_decision)
        kernel.decide(self.rules,
                      (self.epsilon, ACTING_TIE_TOLERANCE, self.q, self.tried, self.allowed),
                      (self.streams.buffer, self.streams.position), self._frames(),
                      self.primitive)
        self.pending = True
        return self.primitive.copy()

    def observe(self, step: WorldStep) -> np.ndarray:
        """Record the outcome of :meth:`next_action`'s primitives (the episode's step rules,
        :func:`tactile_rl.kernels.call_stack.step_end`); returns the agents whose top module
        ended with steps of the episode left (the caller resets their worlds and calls
        :meth:`restart`)."""
        if not self.pending:
            raise RuntimeError("observe() needs the primitives of next_action() first")
        B, record, t = self.size, self.record, self.t
        valid = (self._all_valid if step.valid is None
                 else np.ascontiguousarray(step.valid, dtype=np.bool_).reshape(B))
        if self.classify is None:
            cluster = np.full(B, -1, dtype=np.int64)
        elif self.bins is not None and step.observation[self.sensor_key].numel() == B:
            reading = step.observation[self.sensor_key].numpy(force=True)
            cluster = np.empty(B, dtype=np.int64)
            tabular_episode.equal_division(
                np.ascontiguousarray(reading, dtype=np.float64).reshape(B), *self.bins, cluster)
        else:
            cluster = self.classify(step.observation[self.sensor_key]).numpy().astype(
                np.int64).reshape(B)
        if self.learn_key in step.observation:  # the abstractor's input (and the metrics')
            self.learned.append(step.observation[self.learn_key])
        reward = np.ascontiguousarray(step.reward, dtype=np.float64).reshape(B)
        next_state = np.ascontiguousarray(step.state, dtype=np.int64).reshape(B)
        terminated = (self._no_terminal if step.terminated is None
                      else np.ascontiguousarray(step.terminated, dtype=np.bool_).reshape(B))
        next_start = (next_state if step.next_start is None  # members whose own episode
                      else np.ascontiguousarray(step.next_start, dtype=np.int64).reshape(B))
        n_ended = kernel.step_end(self.setup, t,  # ended were reset (next_start)
                                  (self.primitive, next_state, cluster, reward,
                                   terminated, valid, next_start),
                                  self.tried, self._frames(), record.sample_log(),
                                  record.call_log(), record.step_logs(), record.totals(),
                                  self.scratch)
        self.pending = False
        self.t += 1
        return self.scratch[2][:n_ended].copy()

    def restart(self, rows: np.ndarray, state: np.ndarray) -> None:
        """Start the top module again for agents ``rows`` (their worlds reset to ``state``)."""
        rows = np.ascontiguousarray(rows, dtype=np.int64).reshape(-1)
        kernel.restart(self.setup, rows,
                       np.ascontiguousarray(state, dtype=np.int64).reshape(rows.shape[0]),
                       self._frames())

    def finish(self) -> EpisodeRecord:
        """Cut the calls still running (no failure penalty) and return the record."""
        record = self.record
        kernel.finish(self.rules, self.tracked, self.tried, self._frames(), record.sample_log(),
                      record.call_log())
        if self.learned:
            record.learn = torch.stack([torch.as_tensor(x) for x in self.learned], dim=1)
        return record
