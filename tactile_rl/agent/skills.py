"""Saved skills: carry a curious agent's learned state into an agent that adds exSkills.

A skill set is an exploration checkpoint's agent ``state_dict`` (one row per agent). The task
agent has the same states, primitives and inSkills, plus exSkills: its model tracks more
modules and it solves more of them, so the saved tensors fill the leading part of its own
(section 3.1.3: the inSkills, the model and the abstractor then keep learning in the task).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from tactile_rl.agent.agent import CuriousAgent
from tactile_rl.kernels import sparse_rows

PER_MODULE = ("q", "policy")


def load_skills(agent: CuriousAgent, skills: Mapping[str, Any]) -> None:
    """Copy saved agents' learned state into ``agent`` (which may add exSkills): agent b takes
    skill set b.

    Raises:
        ValueError: the skill set holds another number of agents, or was learned with another
            number of states, primitives or inSkills, or with another kind of abstractor.
    """
    S, A, B = agent.n_states, agent.layout.n_actions, agent.size
    shape = skills.get("model.shape")
    if not isinstance(shape, torch.Tensor) or shape.shape != (4,):
        raise ValueError("this is not a skill set of this version: it has no compact Markov "
                         "model (model.shape, model.entry, model.entry_values)")
    saved_agents, saved_states, saved_actions, _ = (int(x) for x in shape.tolist())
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
    whole model's c, p and d and the k inSkills' r, z, q and dq (the saved agent tracks them
    first); the Q-values and policies of the inSkills, the explorer and the progressor; the
    abstractor. The exSkills' own model values and Q-values are the task agent's.
    Every tensor has the agents' leading dimension.
    """
    state["model.entry"], state["model.entry_values"] = merged_entries(
        (state["model.entry"], state["model.entry_values"]),
        (skills["model.entry"], skills["model.entry_values"]), k)
    for key in PER_MODULE:
        index = (slice(None), slice(0, k + 2))
        state[key][index] = skills[key][index]
    for key, value in skills.items():
        if key.startswith("abstractor."):
            state[key] = value


def merged_entries(task: tuple[torch.Tensor, torch.Tensor],
                   saved: tuple[torch.Tensor, torch.Tensor],
                   k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The model entries ``(keys, values)`` of a task agent that takes a skill set's: of every
    transition, c, p, d and the first ``k`` modules' r, z, q, dq from ``saved`` (zero where it
    has none), the other modules' from ``task``; the entries are those where any value is
    non-zero (the compact layout of :mod:`tactile_rl.markov_model`, keys of the same model
    dimensions)."""
    keys_t, values_t = task[0].numpy(), task[1].numpy()
    keys_s, values_s = saved[0].numpy(), saved[1].numpy()
    modules_t = (values_t.shape[1] - 3) // 4
    modules_s = (values_s.shape[1] - 3) // 4
    own = [first + j for first in sparse_rows.columns(modules_t) for j in range(k, modules_t)]
    keys = np.union1d(keys_s, keys_t[values_t[:, own].any(axis=1)] if own else keys_t[:0])
    values = np.zeros((len(keys), values_t.shape[1]))
    at_s, at_t = np.searchsorted(keys, keys_s), np.searchsorted(keys, keys_t)
    values[at_s, :3] = values_s[:, :3]
    for first_t, first_s in zip(sparse_rows.columns(modules_t), sparse_rows.columns(modules_s),
                                strict=True):
        values[at_s, first_t:first_t + k] = values_s[:, first_s:first_s + k]
    present = np.isin(keys_t, keys)
    values[at_t[present][:, None], np.asarray(own, dtype=np.int64)] = \
        values_t[present][:, own]
    kept = values.any(axis=1)
    return torch.from_numpy(keys[kept]), torch.from_numpy(values[kept])
