"""The curious agent: abstractor, augmented Markov model and modules (paper section 2.1).

At every episode end it updates, in order, the model (with the episode's samples), the
abstractor (with the episode's observations) and then LSPI for every module on the model.
All learned state lives in buffers (and the decision generator's state in extra state), so a
``state_dict`` continues a run bit-exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from tactile_rl.abstractors import Abstractor
from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.engine import EpisodeRecord, EpisodeRunner
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.agent.solve import solve_modules
from tactile_rl.agent.world import World
from tactile_rl.lspi import LspiResult
from tactile_rl.markov_model import AugmentedMarkovModel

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
    """One episode and the updates that followed it."""

    record: EpisodeRecord
    progress: Tensor  # [k] each inSkill's intrinsic reward (its progress, DESIGN 2.3)
    lspi: LspiResult


class CuriousAgent(nn.Module):
    """Explorer, k inSkills, the progressor and optional exSkills on one model.

    Args:
        n_states: |S| of the world.
        n_primitives: P.
        config: learning parameters and execution choices.
        abstractor: one cluster per inSkill (``abstractor.num_clusters == config.k``); None
            for an agent without inSkills (k = 0).
        n_ex_skills: externally rewarded modules (task mode).
        seed: seeds the agent's decision generator.
    """

    q: Tensor  # [modules, S, A] the last solve's Q-values
    policy: Tensor  # [modules, S] its greedy actions
    progress: Tensor  # [k] the last episode's inSkill progress
    episode: Tensor  # () episodes completed

    def __init__(self, n_states: int, n_primitives: int, config: AgentConfig,
                 abstractor: Abstractor | None, n_ex_skills: int = 0, seed: int = 0) -> None:
        super().__init__()
        clusters = 0 if abstractor is None else abstractor.num_clusters
        if clusters != config.k:
            raise ValueError(f"the abstractor has {clusters} clusters but k = {config.k}: "
                             f"one inSkill per cluster")
        self.config = config
        self.n_states = n_states
        self.layout = ModuleLayout(n_primitives, config.k, n_ex_skills, config.ex_skill_actions)
        layout = self.layout
        self.model = AugmentedMarkovModel(n_states, layout.n_actions, layout.n_tracked,
                                          config.model)
        self.abstractor = abstractor
        self.register_buffer("q", torch.zeros(layout.n_modules, n_states, layout.n_actions,
                                              dtype=torch.float64))
        allowed = layout.static_actions()
        self.register_buffer("policy", allowed.long().argmax(-1)[:, None].expand(
            layout.n_modules, n_states).clone())
        self.register_buffer("progress", torch.zeros(config.k, dtype=torch.float64))
        self.register_buffer("episode", torch.zeros((), dtype=torch.long))
        self.rng = np.random.default_rng(seed)
        self.runner = EpisodeRunner(layout, config, abstractor, self.rng)

    # ------------------------------------------------------------- acting
    def run_episode(self, world: World, mode: str = CURIOUS) -> EpisodeResult:
        """One episode (started by the progressor, or by exSkill 0 in task mode), then the
        end-of-episode updates."""
        top, epsilon = self._top_module(mode)
        record = self.runner.run(world, top, self.q.numpy(), self._tried(), epsilon)
        return self.end_episode(record)

    def begin_episode(self, state: int, mode: str = CURIOUS) -> None:
        """Start an episode step by step (``self.runner.next_action`` / ``observe``), for
        loops the agent does not own; :class:`CuriousPolicy` uses it."""
        top, epsilon = self._top_module(mode)
        self.runner.begin(top, self.q.numpy(), self._tried(), epsilon, state)

    def _top_module(self, mode: str) -> tuple[int, float]:
        return top_module(self.layout, self.config, mode)

    def _tried(self) -> np.ndarray:
        return (self.model.counts.sum(dim=-1) > 0).numpy().copy()  # [S, A]

    def end_episode(self, record: EpisodeRecord) -> EpisodeResult:
        """Model, then abstractor, then LSPI for every module (section 3.1.1)."""
        progress = self.model.update_episode(record.samples())[: self.config.k]
        if record.truths and self.abstractor is not None:
            self.abstractor.update(torch.stack([torch.as_tensor(x) for x in record.truths]))
        result = self.solve()
        self.q.copy_(result.q)
        self.policy.copy_(result.policy)
        self.progress.copy_(progress)
        self.episode += 1
        return EpisodeResult(record=record, progress=progress, lspi=result)

    # ------------------------------------------------------------ solving
    def module_rewards(self) -> tuple[Tensor, Tensor]:
        """Every module's r and z on the model, ``[modules, S, A, S]`` each (DESIGN 2.1)."""
        layout, model = self.layout, self.model
        S, A, k = self.n_states, layout.n_actions, layout.k
        shape = (S, A, S)
        arrivals = model.arrivals(slice(0, layout.n_primitives))  # [S']
        explorer = torch.exp(-arrivals).expand(shape)  # r = exp(-c(., ., s'))
        per_call = torch.zeros(A, dtype=torch.float64)
        per_call[layout.n_primitives:layout.n_primitives + k] = self.model.progress()[:k]
        per_call[layout.explorer_action] = self.config.r_x
        progressor = per_call[None, :, None].expand(shape)
        zero = torch.zeros(shape, dtype=torch.float64)
        rewards = [*model.r[:k], explorer, progressor, *model.r[k:]]
        terminations = [*model.z[:k], zero, zero, *model.z[k:]]
        return torch.stack(rewards), torch.stack(terminations)

    def solve(self, primitives_only: bool = False) -> LspiResult:
        """LSPI's fast path for every module at once (:func:`solve_modules`)."""
        start = None if primitives_only else self.policy
        return solve_modules(self.model, self.layout, self.config,
                             self.model.progress()[: self.config.k], start_policy=start,
                             primitives_only=primitives_only)

    # ---------------------------------------------------------- state dict
    def get_extra_state(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
