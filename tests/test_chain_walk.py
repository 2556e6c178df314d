"""ChainWalkEnv: specs, seeded determinism, the plain-torch path, validation."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from envs.chain_walk import ChainWalkConfig, ChainWalkEnv, chain_walk_reset, chain_walk_step


@pytest.mark.parametrize("n_agents", [1, 4])
def test_check_env_specs(n_agents):
    check_env_specs(ChainWalkEnv(batch_size=[n_agents], seed=0))


def test_plain_step_and_env_base_give_identical_trajectories():
    config = ChainWalkConfig()
    actions = torch.randint(2, (60, 4), generator=torch.Generator().manual_seed(5))
    env = ChainWalkEnv(config, batch_size=[4], seed=11)
    td = env.reset()
    env_states, env_sensors, env_rewards = [td["state"]], [td["sensor"]], []
    for action in actions:
        td = env.step(td.set("action", action))["next"]
        env_states.append(td["state"])
        env_sensors.append(td["sensor"])
        env_rewards.append(td["reward"].squeeze(-1))

    generator = torch.Generator().manual_seed(11)
    state, sensor = chain_walk_reset([4], config, generator)
    states, sensors, rewards = [state], [sensor], []
    for action in actions:
        state, sensor, reward = chain_walk_step(state, action, config, generator)
        states.append(state)
        sensors.append(sensor)
        rewards.append(reward)
    assert torch.equal(torch.stack(env_states), torch.stack(states))
    assert torch.equal(torch.stack(env_sensors), torch.stack(sensors))
    assert torch.equal(torch.stack(env_rewards), torch.stack(rewards))


def test_dynamics_statistics_match_the_noise_probabilities():
    config = ChainWalkConfig(n_states=50, start_state=25)
    generator = torch.Generator().manual_seed(0)
    state = torch.full((200_000,), 25)
    nxt, sensor, _ = chain_walk_step(state, torch.ones_like(state), config, generator)
    moves = nxt - state
    assert abs((moves == 1).float().mean() - 0.8) < 0.005
    assert abs((moves == -1).float().mean() - 0.1) < 0.005
    assert abs((moves == 0).float().mean() - 0.1) < 0.005
    # The sensor is the true state except with probability 0.1 (then uniform, which hits
    # the true state 1/50 of the time).
    assert abs((sensor != nxt).float().mean() - 0.1 * (1 - 1 / 50)) < 0.005


def test_ends_reflect_and_goal_pays():
    config = ChainWalkConfig(p_reverse=0.0, p_stay=0.0)
    generator = torch.Generator().manual_seed(0)
    nxt, _, reward = chain_walk_step(torch.tensor([0, 19, 14]), torch.tensor([0, 1, 1]),
                                     config, generator)
    assert nxt.tolist() == [0, 19, 15]
    assert reward.tolist() == [0.0, 1.0, 1.0]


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


def test_the_agent_world_gives_the_env_base_trajectory():
    from envs.chain_world import ChainWalkWorld

    actions = torch.randint(2, (300,), generator=torch.Generator().manual_seed(2))
    env = ChainWalkEnv(batch_size=[], seed=8)
    td = env.reset()
    world = ChainWalkWorld(seed=8)
    first = world.reset()
    assert first.state == int(td["state"]) and int(first.sensor) == int(td["sensor"])
    for action in actions:
        td = env.step(td.set("action", action))["next"]
        obs = world.step(int(action))
        assert (obs.state, int(obs.sensor), obs.external_reward) == (
            int(td["state"]), int(td["sensor"]), float(td["reward"]))
