"""The execution engine: modules calling modules through a call stack (DESIGN 2.1-2.2).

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
  a maker that is an inSkill gets the sample's external reward (the step's, or the sum over
  the call) added to its own reward column; its termination column is unchanged. The makers
  of the samples that contain a step are exactly the modules on the stack at that step, so
  every inSkill active when the reward came is paid, each on its own transition.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from tactile_rl.abstractors import Abstractor
from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.agent.world import Observation, World

OWN, TAU_Z = "own", "tau_z"


@dataclass
class Frame:
    """A module running on the call stack."""

    module: int
    action: int | None  # the action that called it; None for the top-level module
    start_state: int
    steps: int = 0
    clusters: set[int] = field(default_factory=set)
    external_reward: float = 0.0
    goal: bool = False
    last_sample: int = -1  # index of the sample of its last (s, a)


@dataclass
class EpisodeRecord:
    """What one episode produced, in time order."""

    state: list[int] = field(default_factory=list)
    action: list[int] = field(default_factory=list)
    next_state: list[int] = field(default_factory=list)
    duration: list[int] = field(default_factory=list)
    reward: list[np.ndarray] = field(default_factory=list)  # [tracked] per sample
    termination: list[np.ndarray] = field(default_factory=list)
    failure: list[np.ndarray] = field(default_factory=list)
    truths: list[torch.Tensor] = field(default_factory=list)  # abstractor update inputs
    visited: list[int] = field(default_factory=list)  # states after every primitive step
    clusters: list[int] = field(default_factory=list)
    calls: list[tuple[int, int, int, str]] = field(default_factory=list)
    """(caller module, called module, duration, how it ended) for every call."""
    external_reward: float = 0.0
    goals: int = 0

    def samples(self) -> dict[str, torch.Tensor]:
        n_tracked = self.reward[0].shape[0] if self.reward else 0

        def stack(rows: list[np.ndarray]) -> torch.Tensor:
            if not rows:
                return torch.zeros(0, n_tracked, dtype=torch.float64)
            return torch.from_numpy(np.stack(rows))

        return {
            "state": torch.tensor(self.state, dtype=torch.long),
            "action": torch.tensor(self.action, dtype=torch.long),
            "next_state": torch.tensor(self.next_state, dtype=torch.long),
            "duration": torch.tensor(self.duration, dtype=torch.float64),
            "reward": stack(self.reward), "termination": stack(self.termination),
            "failure": stack(self.failure).bool(),
        }


class EpisodeRunner:
    """Runs one episode of a single agent against a :class:`World`.

    Args:
        layout: module and action indices.
        config: the agent's parameters.
        abstractor: classifies each step's sensor reading online.
        rng: the agent's own generator (decisions and tie-breaking).
    """

    def __init__(self, layout: ModuleLayout, config: AgentConfig, abstractor: Abstractor | None,
                 rng: np.random.Generator) -> None:
        self.layout = layout
        self.config = config
        self.abstractor = abstractor
        self.rng = rng
        self.allowed = layout.static_actions().numpy()  # [modules, actions]
        self._tried = np.zeros((0, layout.n_actions), dtype=bool)

    # -------------------------------------------------------------- decisions
    def choose(self, module: int, state: int, on_stack: list[int], q: np.ndarray,
               tried: np.ndarray, epsilon: float) -> int:
        """epsilon-greedy over the module's available actions (section 2.1.3)."""
        available = self.allowed[module].copy()
        for m in on_stack:
            action = self.layout.action_of_module(m)
            if action is not None:
                available[action] = False
        candidates = np.flatnonzero(available)
        if self.rng.random() < epsilon:
            untried = candidates[~tried[state, candidates]]
            pool = untried if untried.size else candidates
            return int(pool[self.rng.integers(pool.size)])
        values = q[module, state, candidates]
        best = candidates[values >= values.max() - 1e-12]
        return int(best[self.rng.integers(best.size)] if best.size > 1 else best[0])

    def _termination(self, frame: Frame) -> str | None:
        layout = self.layout
        if frame.module == layout.progressor:
            return None
        if frame.module < layout.k and frame.module in frame.clusters:
            return OWN
        if frame.module >= layout.k + 2 and frame.goal:
            return OWN
        return TAU_Z if frame.steps >= self.config.tau_z else None

    def _fails(self, module: int) -> bool:
        return self.layout.tracked_column(module) is not None

    # --------------------------------------------------------------- samples
    def _event_vectors(self, clusters: set[int], external_reward: float, goal: bool,
                       maker: int) -> tuple[np.ndarray, np.ndarray]:
        k, n_ex = self.layout.k, self.layout.n_ex_skills
        hit = np.zeros(k + n_ex)
        for c in clusters:
            if c >= 0:  # -1: no abstractor (k = 0)
                hit[c] = 1.0
        reward, termination = hit.copy(), hit
        reward[k:] = external_reward
        termination[k:] = float(goal)
        if self.config.share_external_reward and maker < k:
            reward[maker] += external_reward  # section 3.2.3: the active inSkill is paid too
        return reward, termination

    def _add_sample(self, record: EpisodeRecord, s: int, a: int, s2: int, d: int,
                    clusters: set[int], external_reward: float, goal: bool,
                    maker: int) -> int:
        """Append a sample whose action ``maker`` chose; returns its index."""
        reward, termination = self._event_vectors(clusters, external_reward, goal, maker)
        record.state.append(s)
        record.action.append(a)
        record.next_state.append(s2)
        record.duration.append(d)
        record.reward.append(reward)
        record.termination.append(termination)
        record.failure.append(np.zeros(self.layout.n_tracked))
        return len(record.state) - 1

    def _end_call(self, record: EpisodeRecord, stack: list[Frame], state: int,
                  how: str) -> None:
        """Pop the top frame and record its call sample (and a tau_z failure)."""
        frame = stack.pop()
        if how == TAU_Z and self._fails(frame.module) and frame.last_sample >= 0:
            column = self.layout.tracked_column(frame.module)
            record.failure[frame.last_sample][column] = 1.0
        if frame.action is None:  # the top-level module has no caller
            return
        caller = stack[-1]
        index = self._add_sample(record, frame.start_state, frame.action, state, frame.steps,
                                 frame.clusters, frame.external_reward, frame.goal,
                                 caller.module)
        caller.last_sample = index
        self._tried[frame.start_state, frame.action] = True
        record.calls.append((caller.module, frame.module, frame.steps, how))

    def _unwind(self, record: EpisodeRecord, stack: list[Frame], state: int) -> None:
        """After a primitive step: terminate frames from the top down (DESIGN 2.1)."""
        if self.config.caller_cuts_callee:
            # Literal reading: the lowest frame whose condition holds ends, cutting those above.
            for depth, frame in enumerate(stack):
                how = self._termination(frame)
                if how is not None:
                    while len(stack) > depth + 1:
                        self._end_call(record, stack, state, "cut")
                    self._end_call(record, stack, state, how)
                    break
        while stack:
            how = self._termination(stack[-1])
            if how is None:
                return
            self._end_call(record, stack, state, how)

    # ---------------------------------------------------------------- episode
    def run(self, world: World, top_module: int, q: np.ndarray, tried: np.ndarray,
            epsilon: float) -> EpisodeRecord:
        """One episode of tau_e primitive steps started by ``top_module``.

        Args:
            q: ``[modules, S, A]`` the current Q-values.
            tried: ``[S, A]`` bool, pairs with a recorded transition; updated in place with
                this episode's tries.
        """
        self.begin(top_module, q, tried, epsilon, world.reset().state)
        while not self.done:
            top_ended = self.observe(world.step(self.next_action()))
            if top_ended and not self.done:  # the top module ended: start it again
                self.restart(world.reset().state)
        return self.finish()

    # The same episode step by step, for loops the runner does not own (a TorchRL rollout).
    def begin(self, top_module: int, q: np.ndarray, tried: np.ndarray, epsilon: float,
              state: int) -> None:
        """Start an episode in ``state``."""
        self._record = EpisodeRecord()
        self._tried, self._q, self._epsilon = tried, q, epsilon
        self._top = top_module
        self._stack = [Frame(top_module, None, state)]
        self._state, self._t = state, 0
        self._action: int | None = None

    @property
    def done(self) -> bool:
        """Whether tau_e primitive steps have been taken."""
        return self._t >= self.config.tau_e

    def next_action(self) -> int:
        """Decide (calling modules as needed, in the same time step) until a primitive."""
        while True:
            stack = self._stack
            action = self.choose(stack[-1].module, self._state, [f.module for f in stack],
                                 self._q, self._tried, self._epsilon)
            if self.layout.is_primitive(action):
                self._action = action
                return action
            stack.append(Frame(self.layout.module_of_action(action), action, self._state))

    def observe(self, observation: Observation) -> bool:
        """Record the outcome of :meth:`next_action`'s primitive; True if the top module
        ended (the caller then resets the world and calls :meth:`restart`)."""
        if self._action is None:
            raise RuntimeError("observe() needs a primitive from next_action() first")
        record, stack, state, action = self._record, self._stack, self._state, self._action
        self._action = None
        self._t += 1
        if not observation.valid:
            return self._observe_lost(observation)
        cluster = -1 if self.abstractor is None else int(self.abstractor(observation.sensor))
        reward = observation.external_reward
        goal = reward > 0.0
        self._tried[state, action] = True
        stack[-1].last_sample = self._add_sample(record, state, action, observation.state, 1,
                                                 {cluster}, reward, goal, stack[-1].module)
        for f in stack:
            f.steps += 1
            f.clusters.add(cluster)
            f.external_reward += reward
            f.goal |= goal
        self._state = observation.state
        record.truths.append(observation.truth)
        record.visited.append(self._state)
        record.clusters.append(cluster)
        record.external_reward += reward
        record.goals += int(goal)
        self._unwind(record, stack, self._state)
        return not stack

    # ---- a step whose sensor reading was lost (Observation.valid False; issue 15) -------
    def _observe_lost(self, observation: Observation) -> bool:
        """A lost step: it counts for the calls' durations and tau_z and moves the state, but
        gives no cluster (no inSkill event), no primitive sample (the model does not learn
        its (s, a, s')) and nothing for the abstractor's update. Its frame's last (s, a) is
        then unknown, so a tau_z ending right after it penalises no sample."""
        record, stack = self._record, self._stack
        stack[-1].last_sample = -1
        reward = observation.external_reward
        for f in stack:
            f.steps += 1
            f.external_reward += reward
            f.goal |= reward > 0.0
        self._state = observation.state
        record.visited.append(self._state)
        record.clusters.append(-1)
        record.external_reward += reward
        record.goals += int(reward > 0.0)
        self._unwind(record, stack, self._state)
        return not stack

    def restart(self, state: int) -> None:
        """Start the top module again after it ended (the world was reset to ``state``)."""
        self._stack = [Frame(self._top, None, state)]
        self._state = state

    def finish(self) -> EpisodeRecord:
        """Cut the calls still running (no failure penalty) and return the record."""
        while len(self._stack) > 1:
            self._end_call(self._record, self._stack, self._state, "cut")
        return self._record
