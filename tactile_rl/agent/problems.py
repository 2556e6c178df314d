"""Every module's problem, defined once (paper section 2.1, docs/design.md#module-problems).

A module's problem on the model is: its reward per transition, its termination, whether its
reward is a rate paid on every primitive step of a call, and whether an untried primitive is
optimistic; :class:`~tactile_rl.agent.layout.ModuleLayout` says who may call whom. The
compiled solver (:func:`tactile_rl.kernels.module_solver.solve_agents`) reads these arrays and
knows nothing of module kinds:

| module | reward | termination | rate | optimism |
|---|---|---|---|---|
| inSkill I_j | the model's r_j (cluster j produced) | z_j | no | no |
| explorer X | exp(-c(s')), c = primitive arrivals in s' | none | no | untried primitive: 1 |
| X, ``count-bonus`` | beta / sqrt(n(s, a)), n = tries of (s, a) | none | no | untried: V_max |
| X, ``none`` | 0 | none | no | no |
| progressor G | per call: I_j's progress (per s: ``per-state``), r_x for X | none | yes | no |
| exSkill E_i | the model's r (external reward) | z (goal) | no | no |

The literal reading (``progressor_reward_per_step`` and ``explorer_optimism`` off) pays the
progressor once per call and gives the explorer no optimism. The explorer's two other rewards
(``AgentConfig.explorer_reward``) are the study's baselines (docs/exploration-study.md): a
textbook count-based explorer, MBIE-EB's bonus beta / sqrt(n(s, a)) on a task reward of 0 with
an untried primitive worth V_max = beta / (1 - gamma) (R-max's optimism), and no reward at all
(with epsilon 0 every Q ties, so the explorer acts uniformly at random).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from torch import Tensor

from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.kernels import module_solver
from tactile_rl.markov_model import AugmentedMarkovModel

REWARD_FROM_NOVELTY = -1
"""A ``reward_source``: exp(-c(s')) over the primitives' arrivals (the explorer's)."""
REWARD_PER_CALL = -2
"""A ``reward_source``: a value per action (the progressor's: progress per inSkill call,
r_x)."""
REWARD_COUNT_BONUS = -3
"""A ``reward_source``: ``bonus[m] / sqrt(n(s, a))`` per decision, n = the recorded
transitions from (s, a) (MBIE-EB's bonus); an untried primitive is worth
``bonus[m] / (1 - gamma)``. ``bonus[m] = 0`` is no reward at all."""
NEVER_TERMINATES = -1
"""A ``termination_source``: no event ends the module (it is indexed by another array than
the reward sources, so it may share their -1)."""


@dataclass(frozen=True)
class ModuleProblems:
    """Per module (layout order): where its reward and termination come from, and how its
    reward is paid. ``reward_source[m] >= 0`` and ``termination_source[m] >= 0`` are the
    model's tracked columns; below 0 they are :data:`REWARD_FROM_NOVELTY`,
    :data:`REWARD_PER_CALL` and :data:`NEVER_TERMINATES`."""

    reward_source: np.ndarray  # [M] int64
    termination_source: np.ndarray  # [M] int64
    rate: np.ndarray  # [M] bool, the reward is paid per primitive step of a call
    optimistic: np.ndarray  # [M] bool, an untried primitive is worth 1 and terminates
    bonus: np.ndarray  # [M] float64, beta of a REWARD_COUNT_BONUS module (0 elsewhere)

    @classmethod
    def of(cls, layout: ModuleLayout, config: AgentConfig) -> ModuleProblems:
        """The problems of ``layout``'s modules under ``config`` (computed once per pair; the
        arrays are read-only)."""
        return _problems(layout, config)

    @classmethod
    def _build(cls, layout: ModuleLayout, config: AgentConfig) -> ModuleProblems:
        M = layout.n_modules
        reward = np.full(M, REWARD_FROM_NOVELTY, dtype=np.int64)
        termination = np.full(M, NEVER_TERMINATES, dtype=np.int64)
        for m in range(M):
            column = layout.tracked_column(m)
            if column is not None:  # inSkills and exSkills: the model's r and z
                reward[m] = termination[m] = column
        reward[layout.progressor] = REWARD_PER_CALL
        rate = np.zeros(M, dtype=np.bool_)
        rate[layout.progressor] = config.progressor_reward_per_step
        optimistic = np.zeros(M, dtype=np.bool_)
        bonus = np.zeros(M)
        if config.explorer_reward == "novelty":
            optimistic[layout.explorer] = config.explorer_optimism
        else:  # the baselines: the count bonus (its own optimism), or none (beta = 0)
            reward[layout.explorer] = REWARD_COUNT_BONUS
            if config.explorer_reward == "count-bonus":
                bonus[layout.explorer] = config.count_bonus
        for array in (reward, termination, rate, optimistic, bonus):
            array.setflags(write=False)
        return cls(reward, termination, rate, optimistic, bonus)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays as the compiled solver reads them."""
        return (self.reward_source, self.termination_source, self.rate, self.optimistic,
                self.bonus)


@functools.lru_cache(maxsize=64)
def _problems(layout: ModuleLayout, config: AgentConfig) -> ModuleProblems:
    return ModuleProblems._build(layout, config)


def novelty(model: AugmentedMarkovModel, n_primitives: int) -> np.ndarray:
    """The explorer's reward for arriving in each s': exp(-c(s')), c = how many recorded
    primitive transitions led to s' (module calls do not count a state twice).

    Returns:
        ``[n, S]`` (the model's agents flattened).
    """
    return module_solver.novelty(model.layout, model.n_states, n_primitives)


def inskill_call_gains(model: AugmentedMarkovModel, progress: Tensor | np.ndarray,
                       k: int) -> np.ndarray:
    """``[n, S, k]``: what calling inSkill j in state s pays the progressor.

    Under the ``per-state`` progress form it is r_j(s) (``model.state_progress()``, whose max
    over s is the inSkill's intrinsic reward); under the other forms it is the inSkill's one
    intrinsic reward ``progress`` ``[*B, k]`` in every state (docs/design.md#progress).
    """
    n, S = model.batch_shape.numel(), model.n_states
    if model.config.progress == "per-state":
        per_state = model.state_progress()[..., :k].numpy().reshape(n, S, k)
        return np.ascontiguousarray(per_state, dtype=np.float64)
    gains = np.empty((n, S, k))
    gains[...] = np.asarray(progress, dtype=np.float64).reshape(n, 1, k)
    return gains


def per_call_rewards(layout: ModuleLayout, config: AgentConfig,
                     gains: np.ndarray) -> np.ndarray:
    """The progressor's reward per state and action ``[n, S, A]``: calling I_j pays its gain
    (:func:`inskill_call_gains`), calling the explorer pays r_x; nothing else is in its
    action set.

    Args:
        gains: ``[n, S, k]``.
    """
    n, S, k = gains.shape
    rewards = np.zeros((n, S, layout.n_actions))
    P = layout.n_primitives
    rewards[:, :, P:P + k] = gains
    rewards[:, :, layout.explorer_action] = config.r_x
    return rewards
