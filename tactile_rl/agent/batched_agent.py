"""B independent curious agents learning together: one model, abstractor and solve batch.

Each agent is a :class:`tactile_rl.agent.CuriousAgent` in all but storage: its model, its
abstractor's state, its Q-values and policies are row ``b`` of batched buffers, its decisions
come from its own stream, and at every episode end the model update (Eq. 1), the abstractor
update and LSPI for every module run for all agents at once. An agent gives the episodes it
would give alone with the same streams (tested), so experiments with hundreds of repeats,
such as Figure 5, run as one batch.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor, nn

from tactile_rl.abstractors import Abstractor
from tactile_rl.agent.agent import CURIOUS, top_module
from tactile_rl.agent.batched_engine import BatchedEpisodeRunner, BatchRecord, BatchWorld
from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.agent.skills import merge_skills
from tactile_rl.agent.solve import solve_modules
from tactile_rl.agent.streams import UniformStreams
from tactile_rl.lspi import LspiResult
from tactile_rl.markov_model import AugmentedMarkovModel


class CuriousAgentBatch(nn.Module):
    """``len(seeds)`` curious agents with one layout.

    Args:
        n_states, n_primitives, config, n_ex_skills: as for :class:`CuriousAgent`.
        seeds: one per agent, for its decision stream.
        abstractor: one abstractor whose buffers have batch shape ``[B]``; None when k = 0.
    """

    q: Tensor  # [B, modules, S, A]
    policy: Tensor  # [B, modules, S]
    progress: Tensor  # [B, k]
    episode: Tensor  # ()

    def __init__(self, n_states: int, n_primitives: int, config: AgentConfig,
                 seeds: Sequence[int], abstractor: Abstractor | None,
                 n_ex_skills: int = 0) -> None:
        super().__init__()
        clusters = 0 if abstractor is None else abstractor.num_clusters
        if clusters != config.k:
            raise ValueError(f"the abstractor has {clusters} clusters but k = {config.k}: "
                             f"one inSkill per cluster")
        B = len(seeds)
        self.size, self.n_states, self.config = B, n_states, config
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
        self.streams = UniformStreams(seeds)
        self.runner = BatchedEpisodeRunner(layout, config, B)

    def run_episode(self, world: BatchWorld, mode: str = CURIOUS) -> BatchRecord:
        """One episode of every agent (from a reset of every world), then the updates."""
        top, epsilon = top_module(self.layout, self.config, mode)
        tried = (self.model.counts.sum(dim=-1) > 0).numpy().copy()  # [B, S, A]
        start = world.reset(np.arange(self.size))
        record = self.runner.run(world, top, self.q.numpy(), tried, epsilon, self.streams,
                                 self.abstractor, start)
        self.end_episode(record)
        return record

    def end_episode(self, record: BatchRecord) -> None:
        """Model, then abstractor, then LSPI for every module of every agent."""
        progress = self.model.update_episode(record.samples())[:, : self.config.k]
        if self.abstractor is not None:  # it learns from the true states (the chain walk's)
            self.abstractor.update(torch.from_numpy(record.visited))
        result = self.solve(progress)
        self.q.copy_(result.q)
        self.policy.copy_(result.policy)
        self.progress.copy_(progress)
        self.episode += 1

    def solve(self, progress: Tensor | None = None) -> LspiResult:
        """LSPI's fast path for every module of every agent (:func:`solve_modules`).

        Args:
            progress: ``[B, k]`` the inSkills' progress, if already computed.
        """
        if progress is None:
            progress = self.model.progress()[:, : self.config.k]
        return solve_modules(self.model, self.layout, self.config, progress,
                             start_policy=self.policy)

    def load_skills(self, skills: CuriousAgentBatch) -> None:
        """Take over a batch of saved skill sets, as :func:`tactile_rl.agent.skills.load_skills`
        does for one agent (:func:`~tactile_rl.agent.skills.merge_skills`)."""
        if (skills.size, skills.n_states, skills.config.k) != (self.size, self.n_states,
                                                              self.config.k):
            raise ValueError(f"skills for {skills.size} agents, {skills.n_states} states and "
                             f"k = {skills.config.k} do not fit {self.size} agents, "
                             f"{self.n_states} states and k = {self.config.k}")
        state = self.state_dict()
        merge_skills(state, skills.state_dict(), self.config.k, agent_dims=1)
        self.load_state_dict(state)
