"""The curious agent: abstractor, augmented Markov model and modules (paper section 2.1).

One agent class over a batch axis: ``B = len(seeds)`` independent agents with one layout, a
single agent being B = 1. Agent b's model, abstractor state, Q-values and policies are row b
of batched buffers and its decisions come from its own random stream, so its episodes do not
depend on the batch around it (tested). At every episode end it updates, in order, the model
(with the episode's samples, Eq. 1), the abstractor (with the episode's observations) and then
LSPI for every module of every agent. All learned state lives in buffers and the streams'
state in extra state, so a ``state_dict`` continues a run bit-exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from tactile_rl.abstractors import Abstractor
from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.engine import EpisodeRecord, EpisodeRunner
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.agent.problems import ModuleProblems
from tactile_rl.agent.solve import solve_modules
from tactile_rl.agent.streams import UniformStreams
from tactile_rl.agent.world import World
from tactile_rl.lspi import LspiResult
from tactile_rl.markov_model import AugmentedMarkovModel
from tactile_rl.numpy_views import BufferViews
from tactile_rl.threads import one_thread_for_small_work

CURIOUS, TASK = "curious", "task"


def top_module(layout: ModuleLayout, config: AgentConfig, mode: str) -> tuple[int, float]:
    """The module that runs an episode and the epsilon of its modules: the progressor in
    curious mode, exSkill 0 in task mode."""
    if mode == CURIOUS:
        return layout.progressor, config.epsilon
    if mode == TASK:
        if layout.n_ex_skills == 0:
            raise ValueError("task mode needs an exSkill (n_ex_skills >= 1)")
        return layout.ex_skill(0), config.ex_skill_epsilon
    raise ValueError(f"mode must be {CURIOUS!r} or {TASK!r}, got {mode!r}")


@dataclass
class EpisodeResult:
    """One episode of every agent and the updates that followed it."""

    record: EpisodeRecord
    # [B, k] each inSkill's intrinsic reward (its progress, docs/design.md#progress)
    progress: Tensor
    lspi: LspiResult


def abstractor_batch_shape(abstractor: Abstractor) -> tuple[int, ...]:
    """The batch dimensions of an abstractor's state (``()`` for one agent's)."""
    return tuple(getattr(abstractor, "batch_shape", ()))


class CuriousAgent(BufferViews):
    """Explorer, k inSkills, the progressor and optional exSkills on one model, for each of
    ``B = len(seeds)`` agents.

    Args:
        n_states: |S| of the world.
        n_primitives: P.
        config: learning parameters and execution choices.
        abstractor: one cluster per inSkill (``abstractor.num_clusters == config.k``), with
            batch shape ``[B]`` (one state per agent) or, for B = 1, unbatched; None for an
            agent without inSkills (k = 0).
        n_ex_skills: externally rewarded modules (task mode).
        seeds: one per agent, for its decision stream (an int: one agent).
        sensor_key: the world observation the abstractor classifies at every step.
        learn_key: the observation the abstractor's update learns from (default: the
            sensor; the chain walk's equal division learns the range of the true ``state``).
    """

    q: Tensor  # [B, modules, S, A] the last solve's Q-values
    policy: Tensor  # [B, modules, S] its greedy actions
    progress: Tensor  # [B, k] the last episode's inSkill progress
    episode: Tensor  # () episodes completed

    def __init__(self, n_states: int, n_primitives: int, config: AgentConfig,
                 abstractor: Abstractor | None, n_ex_skills: int = 0,
                 seeds: int | Sequence[int] = 0, sensor_key: str = "sensor",
                 learn_key: str | None = None) -> None:
        super().__init__()
        seed_list = [int(seeds)] if isinstance(seeds, int) else [int(s) for s in seeds]
        B = len(seed_list)
        if B < 1:
            raise ValueError("CuriousAgent needs at least one seed (one agent)")
        clusters = 0 if abstractor is None else abstractor.num_clusters
        if clusters != config.k:
            raise ValueError(f"the abstractor has {clusters} clusters but k = {config.k}: "
                             f"one inSkill per cluster")
        if abstractor is not None and abstractor_batch_shape(abstractor) not in ((B,), ()):
            raise ValueError(f"the abstractor's batch shape {abstractor_batch_shape(abstractor)}"
                             f" does not fit {B} agents (give it batch_shape=[{B}])")
        if abstractor is not None and abstractor_batch_shape(abstractor) == () and B > 1:
            raise ValueError(f"{B} agents need an abstractor with batch_shape=[{B}] (one "
                             f"state per agent); an unbatched one serves one agent")
        self.size, self.n_states, self.config = B, n_states, config
        self.sensor_key = sensor_key
        self.learn_key = sensor_key if learn_key is None else learn_key
        self.layout = ModuleLayout(n_primitives, config.k, n_ex_skills, config.ex_skill_actions)
        layout = self.layout
        self.model = AugmentedMarkovModel(n_states, layout.n_actions, layout.n_tracked,
                                          config.model, batch_shape=(B,))
        self.abstractor = abstractor
        self.register_buffer("q", torch.zeros(B, layout.n_modules, n_states, layout.n_actions,
                                              dtype=torch.float64))
        first_allowed = layout.static_actions().long().argmax(-1)  # [modules]
        self.register_buffer("policy", first_allowed[None, :, None].expand(
            B, layout.n_modules, n_states).clone())
        self.register_buffer("progress", torch.zeros(B, config.k, dtype=torch.float64))
        self.register_buffer("episode", torch.zeros((), dtype=torch.long))
        self.streams = UniformStreams(seed_list)
        self.runner = EpisodeRunner(layout, config, B)
        self.problems = ModuleProblems.of(layout, config)

    # ------------------------------------------------------------- acting
    def run_episode(self, world: World, mode: str = CURIOUS) -> EpisodeResult:
        """One episode of every agent (from a reset of every world member, started by the
        progressor, or by exSkill 0 in task mode), then the end-of-episode updates, then the
        world's own ``end_episode()`` if it has one (a state abstraction learning from the
        episode: :class:`tactile_rl.agent.world.World`)."""
        one_thread_for_small_work(self.model.dense_size)  # 1.6x faster at B = 1 (measured)
        top, epsilon = top_module(self.layout, self.config, mode)
        tried = self.model.recorded()  # [B, S, A]
        record = self.runner.run(world, top, self._view("q"), tried, epsilon, self.streams,
                                 self.abstractor, self.sensor_key, self.learn_key)
        result = self.end_episode(record)
        end_of_world_episode = getattr(world, "end_episode", None)
        if end_of_world_episode is not None:
            end_of_world_episode()
        return result

    def end_episode(self, record: EpisodeRecord) -> EpisodeResult:
        """Model, then abstractor, then LSPI for every module of every agent (3.1.1)."""
        one_thread_for_small_work(self.model.dense_size)
        k = self.config.k
        progress = self.model.update_arrays(*record.sample_arrays())[:, :k]  # [B, k]
        if self.abstractor is not None and record.learn is not None:
            self._update_abstractor(record.learn, record.valid)
        result = self.solve(progress)
        np.copyto(self._view("q"), result.q.numpy())
        np.copyto(self._view("policy"), result.policy.numpy())
        np.copyto(self._view("progress"), progress)
        self._view("episode")[...] += 1
        return EpisodeResult(record=record, progress=torch.from_numpy(progress.copy()),
                             lspi=result)

    def _view(self, name: str) -> np.ndarray:
        """A NumPy view of buffer ``name``, made once."""
        return self.numpy_view(name, lambda: getattr(self, name).numpy())

    def _update_abstractor(self, learn: Tensor, valid: np.ndarray) -> None:
        """Give the abstractor the episode's usable observations (``learn`` ``[B, T, ...]``)."""
        assert self.abstractor is not None
        every = bool(valid.all())
        if abstractor_batch_shape(self.abstractor) == ():  # one agent's abstractor
            self.abstractor.update(learn[0] if every else learn[0][torch.from_numpy(valid[0])])
        elif every:
            self.abstractor.update(learn)
        else:
            raise ValueError("lost sensor windows in a batch of agents: a batched abstractor "
                             "cannot leave out one agent's observations; run B = 1")

    # ------------------------------------------------------------ solving
    def solve(self, progress: Tensor | np.ndarray | None = None,
              primitives_only: bool = False) -> LspiResult:
        """LSPI's fast path for every module of every agent (:func:`solve_modules`).

        Args:
            progress: ``[B, k]`` the inSkills' progress, if already computed.
            primitives_only: every module that may use primitives uses nothing else (no warm
                start then: the action sets differ).
        """
        if progress is None:
            progress = self.model.progress()[:, : self.config.k]
        start = None if primitives_only else self._view("policy")
        return solve_modules(self.model, self.layout, self.config, progress,
                             start_policy=start, primitives_only=primitives_only,
                             problems=self.problems, start_q=self._view("q"))

    # ---------------------------------------------------------- state dict
    def get_extra_state(self) -> dict[str, Any]:
        state = self.streams.state_dict()
        return {"generators": state["generators"],
                "buffer": torch.from_numpy(state["buffer"]),
                "position": torch.from_numpy(state["position"])}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.streams.load_state_dict({"generators": state["generators"],
                                      "buffer": state["buffer"].numpy(),
                                      "position": state["position"].numpy()})
