"""Where each module and action sits, and each module's static action set
(docs/design.md#module-problems).

Actions: ``[0, P)`` primitives, then one column per inSkill, then the explorer (a call is an
action). Modules, in the order the solver batches them: the k inSkills, the explorer, the
progressor, then the exSkills. The model tracks r and z for the inSkills and exSkills
(``tracked`` columns): the explorer's reward comes from counts, the progressor's from progress.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


@dataclass(frozen=True)
class ModuleLayout:
    """Indices of modules and actions for P primitives, k inSkills and E exSkills."""

    n_primitives: int
    k: int
    n_ex_skills: int = 0
    ex_skill_actions: str = "primitives"

    @property
    def n_actions(self) -> int:
        return self.n_primitives + self.k + 1

    @property
    def n_modules(self) -> int:
        return self.k + 2 + self.n_ex_skills

    @property
    def n_tracked(self) -> int:
        return self.k + self.n_ex_skills

    @property
    def explorer(self) -> int:
        return self.k

    @property
    def progressor(self) -> int:
        return self.k + 1

    def ex_skill(self, i: int) -> int:
        return self.k + 2 + i

    def inskill_action(self, j: int) -> int:
        return self.n_primitives + j

    @property
    def explorer_action(self) -> int:
        return self.n_primitives + self.k

    def module_of_action(self, action: int) -> int:
        """The module an action calls (actions >= P)."""
        return action - self.n_primitives

    def action_of_module(self, module: int) -> int | None:
        """The action that calls ``module``, or None if it cannot be called."""
        return self.n_primitives + module if module <= self.k else None

    def tracked_column(self, module: int) -> int | None:
        """The model's r/z column of ``module`` (inSkills and exSkills), else None."""
        if module < self.k:
            return module
        if module >= self.k + 2:
            return self.k + module - (self.k + 2)
        return None

    def is_primitive(self, action: int) -> bool:
        return action < self.n_primitives

    def static_actions(self, primitives_only: bool = False) -> Tensor:
        """Bool ``[modules, actions]``: each module's static action set
        (docs/design.md#module-problems), as a new tensor (:func:`allowed_actions` gives a
        shared read-only array)."""
        return torch.from_numpy(allowed_actions(self, primitives_only).copy())

    def _static_actions(self, primitives_only: bool) -> Tensor:
        """The action sets, built. With ``primitives_only``, every module that may use
        primitives uses nothing else (Figure 3's middle row); the progressor keeps its module
        actions."""
        P, k = self.n_primitives, self.k
        allowed = torch.zeros(self.n_modules, self.n_actions, dtype=torch.bool)
        allowed[:k, :P] = True
        if not primitives_only:
            allowed[:k, P:P + k] = ~torch.eye(k, dtype=torch.bool)  # other inSkills
            allowed[self.explorer, P:P + k] = True
        allowed[self.explorer, :P] = True
        allowed[self.progressor, P:] = True  # explorer + inSkills, no primitives
        for i in range(self.n_ex_skills):
            row = self.ex_skill(i)
            allowed[row, :P] = True
            if not primitives_only and self.ex_skill_actions != "primitives":
                allowed[row, self.explorer_action] = True
                if self.ex_skill_actions == "primitives+explorer+inskills":
                    allowed[row, P:P + k] = True
        return allowed

    def primitive_mask(self) -> Tensor:
        return torch.arange(self.n_actions) < self.n_primitives


@functools.lru_cache(maxsize=64)
def allowed_actions(layout: ModuleLayout, primitives_only: bool = False) -> np.ndarray:
    """:meth:`ModuleLayout.static_actions` as a read-only NumPy array, computed once per
    layout (the solver and the engine read it every episode)."""
    allowed = np.ascontiguousarray(layout._static_actions(primitives_only).numpy())
    allowed.setflags(write=False)
    return allowed
