"""The chain walk: its dynamics by hand and in statistics, the batched walks, ChainWalkEnv's
specs and seeded determinism, validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from tactile_rl.envs.chain_walk import ChainWalk, ChainWalkConfig, ChainWalkEnv, chain_walk_tables
from tactile_rl.kernels.tabular_episode import tabular_step


def chain_walk_step(state, action, draws, config):
    """One step of every walk from the given draws ``[3, B]`` (move, noisy?, reading)."""
    tables = chain_walk_tables(config)
    state = np.array(state, dtype=np.int64)
    next_state, sensor = np.empty_like(state), np.empty_like(state)
    reward = np.empty(state.shape[0])
    tabular_step(tables.next_state, tables.cumulative, tables.reward, tables.noise, state,
                 np.asarray(action, dtype=np.int64), np.ascontiguousarray(draws.T),
                 np.zeros(state.shape[0], dtype=np.int64), next_state, sensor, reward)
    return next_state, sensor, reward


@pytest.mark.parametrize("n_agents", [1, 4])
def test_check_env_specs(n_agents):
    check_env_specs(ChainWalkEnv(batch_size=[n_agents], seed=0))


def test_one_step_by_hand():
    config = ChainWalkConfig()  # p_reverse 0.1, p_stay 0.1, noise 0.1, 20 states
    state = np.array([5, 5, 5, 0, 15])
    action = np.array([1, 1, 1, 0, 1])
    draws = np.array([[0.05, 0.15, 0.5, 0.5, 0.9],  # reverse, stay, move, move (reflect), move
                      [0.5, 0.5, 0.05, 0.5, 0.5],  # the third reading is noisy ...
                      [0.0, 0.0, 0.52, 0.0, 0.0]])  # ... and reads floor(0.52 * 20) = 10
    next_state, sensor, reward = chain_walk_step(state, action, draws, config)
    assert next_state.tolist() == [4, 5, 6, 0, 16]
    assert sensor.tolist() == [4, 5, 10, 0, 16]
    assert reward.tolist() == [0.0, 0.0, 0.0, 0.0, 1.0]


def test_dynamics_statistics_match_the_noise_probabilities():
    config = ChainWalkConfig(n_states=50, start_state=25)
    state = np.full(200_000, 25)
    draws = np.random.default_rng(0).random((3, state.size))
    nxt, sensor, _ = chain_walk_step(state, np.ones_like(state), draws, config)
    moves = nxt - state
    assert abs((moves == 1).mean() - 0.8) < 0.005
    assert abs((moves == -1).mean() - 0.1) < 0.005
    assert abs((moves == 0).mean() - 0.1) < 0.005
    # The sensor is the true state except with probability 0.1 (then uniform, which hits
    # the true state 1/50 of the time).
    assert abs((sensor != nxt).mean() - 0.1 * (1 - 1 / 50)) < 0.005


def test_the_walks_of_a_batch_follow_the_rules():
    walk = ChainWalk(seeds=list(range(2000)))
    walk.reset(np.arange(2000))
    step = walk.step(np.ones(2000, dtype=np.int64))  # right from state 0
    share = {s: float((step.state == s).mean()) for s in (0, 1)}
    assert abs(share[1] - 0.8) < 0.03 and abs(share[0] - 0.2) < 0.03  # reverse reflects
    sensor = step.observation["sensor"].numpy()
    assert abs(float((sensor != step.state).mean()) - 0.1 * 19 / 20) < 0.02
    assert not step.reward.any()


def test_a_walk_does_not_depend_on_its_batch():
    alone, together = ChainWalk(seeds=[7]), ChainWalk(seeds=[3, 7, 9])
    actions = np.random.default_rng(1).integers(0, 2, (50, 3))
    alone.reset(np.array([0]))
    together.reset(np.arange(3))
    for action in actions:
        a, b = alone.step(action[1:2]), together.step(action)
        assert a.state[0] == b.state[1]
        assert a.observation["sensor"][0] == b.observation["sensor"][1]


def test_seed_determinism_and_state_dict_round_trip():
    def seeded_rollout(env):
        torch.manual_seed(1)  # rollout's random actions come from torch's global RNG
        return env.rollout(10, break_when_any_done=False)

    env = ChainWalkEnv(batch_size=[3], seed=4)
    first = seeded_rollout(env)
    assert torch.equal(first["next", "sensor"],
                       seeded_rollout(ChainWalkEnv(batch_size=[3], seed=4))["next", "sensor"])
    saved = env.state_dict()
    start = first["next"][..., -1].select("state", "sensor")
    torch.manual_seed(0)
    expected = env.rollout(10, break_when_any_done=False, auto_reset=False,
                           tensordict=start.clone())
    other = ChainWalkEnv(batch_size=[3], seed=99)
    other.load_state_dict(saved)
    torch.manual_seed(0)
    again = other.rollout(10, break_when_any_done=False, auto_reset=False,
                          tensordict=start.clone())
    assert torch.equal(expected["next", "state"], again["next", "state"])
    assert torch.equal(expected["next", "sensor"], again["next", "sensor"])


def test_partial_reset_restarts_only_masked_agents():
    env = ChainWalkEnv(ChainWalkConfig(p_reverse=0, p_stay=0), batch_size=[2], seed=0)
    td = env.reset()
    td = env.step(td.set("action", torch.tensor([1, 1])))["next"]
    assert td["state"].tolist() == [1, 1]
    td["_reset"] = torch.tensor([[True], [False]])
    reset = env.reset(td)
    assert reset["state"].tolist() == [0, 1]


@pytest.mark.parametrize(("field", "value"), [
    ("n_states", 1), ("p_reverse", -0.1), ("p_stay", 1.2), ("p_sensor_noise", 2.0),
    ("start_state", 20), ("goal_states", (25,)),
])
def test_invalid_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ChainWalkConfig(**{field: value})


def test_noise_probabilities_summing_above_one_are_rejected():
    with pytest.raises(ValueError, match="p_reverse \\+ p_stay"):
        ChainWalkConfig(p_reverse=0.6, p_stay=0.5)


def test_the_env_base_steps_the_same_walks_as_the_engine():
    actions = torch.randint(2, (300, 2), generator=torch.Generator().manual_seed(2))
    env = ChainWalkEnv(batch_size=[2], seed=8)
    td = env.reset()
    world = ChainWalk(seeds=[8, 9])
    first = world.reset(np.arange(2))
    assert first.state.tolist() == td["state"].tolist() == td["sensor"].tolist()
    for action in actions:
        td = env.step(td.set("action", action))["next"]
        step = world.step(action.numpy())
        assert step.state.tolist() == td["state"].tolist()
        assert step.observation["sensor"].tolist() == td["sensor"].tolist()
        assert step.reward.tolist() == td["reward"].squeeze(-1).tolist()
