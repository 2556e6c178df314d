"""The model-only demo: a model learned from a random walk solves the goal task."""

from __future__ import annotations

import pytest

from tactile_rl.trainers.demo import solve_goal_task


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_walk_model_moves_right_toward_the_goal(seed):
    policy, q, visits = solve_goal_task(steps=2000, seed=seed)
    assert (visits > 0).all()  # the walk covered the chain
    assert policy[:15].tolist() == [1] * 15  # right, toward states 16-20, in every state
    assert (q[:15, 1] > q[:15, 0]).all()
