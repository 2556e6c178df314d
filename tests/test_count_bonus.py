"""The count-based explorer (``explorer_reward = count-bonus``) against a hand-computed 3-state
MDP: its bonus beta / sqrt(n(s, a)), the V_max of an untried primitive, and its greedy
actions; and the ``none`` explorer, whose Q all tie (uniformly random acting)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactile_rl.agent import AgentConfig
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.agent.solve import solve_modules
from tactile_rl.markov_model import AugmentedMarkovModel

LEFT, RIGHT = 0, 1


def three_state_model() -> tuple[AugmentedMarkovModel, ModuleLayout]:
    """States 0, 1, 2; primitives left and right (then the explorer's call column). Recorded:
    (0, left) -> 0 four times, (0, right) -> 1 once, (1, left) -> 0 four times; (1, right)
    and both primitives in state 2 are untried."""
    layout = ModuleLayout(n_primitives=2, k=0)
    S, A = 3, layout.n_actions
    counts = torch.zeros(1, S, A, S, dtype=torch.float64)
    counts[0, 0, LEFT, 0] = 4
    counts[0, 0, RIGHT, 1] = 1
    counts[0, 1, LEFT, 0] = 4
    p = counts / counts.sum(-1, keepdim=True).clamp(min=1)
    model = AugmentedMarkovModel(S, A, 0, batch_shape=(1,))
    model.load_dense(counts=counts, p=p, d=(p > 0).double())
    return model, layout


def explorer_q(config: AgentConfig) -> tuple[np.ndarray, np.ndarray]:
    model, layout = three_state_model()
    solved = solve_modules(model, layout, config, torch.zeros(1, 0))
    assert bool(solved.converged.all())
    return (solved.q[0, layout.explorer, :, :2].numpy(),
            solved.policy[0, layout.explorer].numpy())


def test_the_bonus_is_beta_over_the_root_of_the_count():
    # gamma = 0: Q is the one-step reward. beta = 2: n = 4 pays 2 / 2 = 1, n = 1 pays 2, and
    # an untried primitive pays V_max = beta / (1 - 0) = 2.
    q, _ = explorer_q(AgentConfig(k=0, gamma=0.0, explorer_reward="count-bonus",
                                  count_bonus=2.0))
    np.testing.assert_array_equal(q, [[1.0, 2.0], [1.0, 2.0], [2.0, 2.0]])


def test_the_first_greedy_actions_go_to_the_least_tried():
    # gamma = 0.9, beta = 2, V_max = 2 / 0.1 = 20. By hand: Q(1, right) = Q(2, .) = 20 (untried);
    # V(1) = max(20, 1 + 0.9 V(0)); Q(0, right) = 2 + 0.9 V(1) = 20 and Q(0, left) =
    # 1 + 0.9 V(0) <= 1 + 0.9 * 20 = 19, so V(0) = 20, Q(0, left) = Q(1, left) = 19.
    q, policy = explorer_q(AgentConfig(k=0, gamma=0.9, explorer_reward="count-bonus",
                                       count_bonus=2.0))
    np.testing.assert_allclose(q, [[19.0, 20.0], [19.0, 20.0], [20.0, 20.0]], rtol=0,
                               atol=1e-12)
    assert policy.tolist() == [RIGHT, RIGHT, LEFT]  # state 2 ties: the lowest action


def test_the_novelty_explorer_differs_and_none_ties_everywhere():
    q_novelty, _ = explorer_q(AgentConfig(k=0, gamma=0.9))
    q_bonus, _ = explorer_q(AgentConfig(k=0, gamma=0.9, explorer_reward="count-bonus"))
    assert not np.allclose(q_novelty, q_bonus)
    q_none, _ = explorer_q(AgentConfig(k=0, gamma=0.9, explorer_reward="none"))
    np.testing.assert_array_equal(q_none, np.zeros((3, 2)))


@pytest.mark.parametrize("beta", [0.0, -1.0, float("nan"), float("inf")])
def test_a_bad_beta_is_refused(beta):
    with pytest.raises(ValueError, match="count_bonus"):
        AgentConfig(explorer_reward="count-bonus", count_bonus=beta)
