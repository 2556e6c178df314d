"""Saved skills: carry a curious agent's learned state into an agent that adds exSkills.

A skill set is an exploration checkpoint's agent ``state_dict`` (one row per agent). The task
agent has the same states, primitives and inSkills, plus exSkills: its model tracks more
modules and it solves more of them, so the saved tensors fill the leading part of its own
(section 3.1.3: the inSkills, the model and the abstractor then keep learning in the task).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch

from tactile_rl.agent.agent import CuriousAgent

SHARED = ("model.counts", "model.p", "model.d")
PER_TRACKED = ("model.r_by_entry", "model.z_by_entry", "model.q_by_entry", "model.dq_by_entry")
"""Per tracked module, transition-major: the module is the last dimension."""
PER_MODULE = ("q", "policy")


def load_skills(agent: CuriousAgent, skills: Mapping[str, Any]) -> None:
    """Copy saved agents' learned state into ``agent`` (which may add exSkills): agent b takes
    skill set b.

    Raises:
        ValueError: the skill set holds another number of agents, or was learned with another
            number of states, primitives or inSkills, or with another kind of abstractor.
    """
    S, A, B = agent.n_states, agent.layout.n_actions, agent.size
    saved_p = skills.get("model.p")
    if not isinstance(saved_p, torch.Tensor) or saved_p.dim() != 4:
        raise ValueError("this is not a skill set of this version: it has no batched Markov "
                         "model (model.p [agents, S, A, S])")
    saved_agents, saved_states, saved_actions = saved_p.shape[:3]
    k = agent.config.k
    if saved_agents != B:
        raise ValueError(f"the skill set holds {saved_agents} agents (a run of several seeds, "
                         f"explore --seeds); the task runs {B}: pass a run of one --seed")
    if saved_states != S:
        raise ValueError(f"the skill set was learned on {saved_states} states; the task has {S}")
    if saved_actions != A:
        raise ValueError(
            f"the skill set has {saved_actions - agent.layout.n_primitives - 1} inSkills over "
            f"{saved_actions} actions; the task agent has k = {k} ({A} actions)")
    state = agent.state_dict()
    merge_skills(state, skills, k)
    agent.load_state_dict(state)


def merge_skills(state: dict[str, Any], skills: Mapping[str, Any], k: int) -> None:
    """Write a skill set's learned tensors into a task agent's ``state_dict`` in place: the
    whole model's counts, p and d; the k inSkills' r, z, q and dq (the saved agent tracks them
    first); the Q-values and policies of the inSkills, the explorer and the progressor; the
    abstractor. The exSkills' own entries keep their fresh values.
    Every tensor has the agents' leading dimension.
    """
    for key in SHARED:
        state[key] = skills[key].clone()
    for key in PER_TRACKED:
        state[key][..., :k] = skills[key][..., :k]
    for key in PER_MODULE:
        index = (slice(None), slice(0, k + 2))
        state[key][index] = skills[key][index]
    for key, value in skills.items():
        if key.startswith("abstractor."):
            state[key] = value
