"""Gymnasium envs as worlds (``--env gym:<ID>``): a continuous env written here whose grid
states are known by hand, the classic-control envs through every abstractor, a resume that
continues bit-exactly, 32 agents in lockstep against each one alone, env options, terminal
flags, users' modules in the current folder and the errors."""

from __future__ import annotations

import math
import sys
import textwrap

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces

from tactile_rl.abstractors import EqualDivision, GridAbstractor, KMeansAbstractor
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.envs.gym.config import GymConfig
from tactile_rl.envs.gym.world import build_gym
from tactile_rl.trainers.checkpoint import load_checkpoint, save_checkpoint
from tactile_rl.trainers.experiments.abstraction_picture import (
    draw_abstraction,
    greedy_rollouts,
    inskill_success,
    observation_dims,
)

PLANE = "TactileTestPlane-v0"


class Plane(gymnasium.Env):
    """A point in the unit square from (0.1, 0.1): action 0 moves it +0.25 in x, 1 +0.25 in y,
    2 leaves it (clipped to the square); reaching x = y = 1 ends the episode (terminated).
    With ``unbounded_y`` the y bound is declared infinite."""

    def __init__(self, unbounded_y: bool = False) -> None:
        low, high = (-math.inf, math.inf) if unbounded_y else (0.0, 1.0)
        self.observation_space = spaces.Box(np.array([0.0, low], dtype=np.float32),
                                            np.array([1.0, high], dtype=np.float32))
        self.action_space = spaces.Discrete(3)
        self.position = np.zeros(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = np.array([0.1, 0.1])
        return self.position.astype(np.float32), {}

    def step(self, action):
        if action < 2:
            self.position[action] = min(1.0, self.position[action] + 0.25)
        terminated = bool((self.position >= 1.0).all())
        return self.position.astype(np.float32), 0.0, terminated, False, {}


gymnasium.register(PLANE, entry_point=Plane, max_episode_steps=50)


def agent_for(parts, **config):
    return CuriousAgent(parts.n_states, parts.n_primitives, AgentConfig(**config),
                        parts.abstractor, seeds=[s + 7 for s in range(parts.world.batch_size)],
                        sensor_key=parts.sensor_key, learn_key=parts.learn_key)


def test_grid_states_of_a_continuous_env_written_here():
    parts = build_gym(GymConfig(PLANE, abstract_states=4), "grid", 2, [0], 100)
    assert (parts.continuous, parts.n_states, parts.abstractor_kind) == (True, 4, "grid")
    world = parts.world
    # 2 x 2 cells cut at 0.5: index 2 * (x cell) + (y cell)
    assert world.reset(np.array([0])).state.tolist() == [0]  # (0.1, 0.1)
    states = [int(world.step(np.array([a])).state[0]) for a in (0, 0, 1, 1, 2, 0, 0)]
    # (0.35, 0.1) (0.6, 0.1) (0.6, 0.35) (0.6, 0.6) (0.6, 0.6) (0.85, 0.6) (1.0, 0.6)
    assert states == [0, 2, 2, 3, 3, 3, 3]
    assert isinstance(parts.abstractor, KMeansAbstractor)  # the grid's inSkills: k-means


def test_the_state_abstraction_learns_at_the_episode_end():
    # y declared unbounded: its range is learned from the observations the world saw
    parts = build_gym(GymConfig(PLANE, {"unbounded_y": True}, abstract_states=4), "grid", 2,
                      [0], 100)
    world = parts.world
    world.reset(np.array([0]))
    assert [int(world.step(np.array([1])).state[0]) for _ in range(2)] == [0, 0]  # one y cell
    world.step(np.array([0]))
    world.step(np.array([0]))  # seen: y in [0.35, 0.6], x up to 0.6
    world.end_episode()
    grid = world.state_abstraction.member(0)
    assert isinstance(grid, GridAbstractor)
    assert grid.low[1].item() == pytest.approx(0.35) and grid.high[1].item() == pytest.approx(0.6)
    world.reset(np.array([0]))  # (0.1, 0.1): y below the range, cell 0; then y 0.35 and 0.6
    assert [int(world.step(np.array([a])).state[0]) for a in (1, 1, 0, 0)] == [0, 1, 1, 3]


@pytest.mark.parametrize(("env_id", "abstractor"), [
    ("MountainCar-v0", ""), ("CartPole-v1", ""), ("Acrobot-v1", ""), ("CartPole-v1", "grid"),
    ("MountainCar-v0", "autoencoder")])
def test_a_curious_agent_explores_classic_control(env_id, abstractor):
    parts = build_gym(GymConfig(env_id, abstract_states=16 if abstractor != "grid" else None),
                      abstractor, 3, [0], 100)
    assert parts.continuous and parts.sensor_key == parts.learn_key == "observation"
    agent = agent_for(parts, k=3, tau_e=40, tau_z=10)
    visited = set()
    for _ in range(4):
        record = agent.run_episode(parts.world).record
        visited |= set(record.visited[0].tolist())
    assert len(visited) > 2 and max(visited) < parts.n_states
    assert parts.world.state_abstraction.fitted and agent.abstractor.fitted
    assert len(set(record.clusters[0].tolist())) > 1  # the inSkills' clusters are in use


def episode_records(agent, world, episodes):
    out = []
    for _ in range(episodes):
        record = agent.run_episode(world).record
        out.append((record.visited.copy(), record.actions.copy(), record.clusters.copy()))
    return out


def test_a_resume_continues_bit_exactly(tmp_path):
    def fresh():
        parts = build_gym(GymConfig("MountainCar-v0", abstract_states=8), "", 3, [0], 100)
        return agent_for(parts, k=3, tau_e=20, tau_z=8), parts.world

    agent, world = fresh()
    straight = episode_records(agent, world, 30)
    agent, world = fresh()
    episode_records(agent, world, 20)
    path = save_checkpoint(tmp_path / "last.pt", {"agent": agent.state_dict(),
                                                  "world": world.state_dict()})
    saved = load_checkpoint(path)  # as a run's checkpoint is read: weights_only
    agent, world = fresh()  # rebuilt from the saved state
    agent.load_state_dict(saved["agent"])
    world.load_state_dict(saved["world"])
    resumed = episode_records(agent, world, 10)
    for (a, b) in zip(straight[20:], resumed, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
    again, again_world = fresh()
    episode_records(again, again_world, 30)
    for key, value in again.state_dict().items():  # the learned state is the same too
        if torch.is_tensor(value):
            assert torch.equal(value, agent.state_dict()[key]), key
    for key, value in again_world.state_dict()["state_abstraction"].items():
        if torch.is_tensor(value):
            assert torch.equal(value, world.state_dict()["state_abstraction"][key]), key


def test_32_agents_in_lockstep_equal_each_agent_alone():
    seeds = list(range(32))
    batch = build_gym(GymConfig("FrozenLake-v1"), "", 2, seeds, 100)
    assert isinstance(batch.abstractor, EqualDivision) and batch.abstractor.batch_shape == (32,)
    together = episode_records(agent_for(batch, k=2, tau_e=30), batch.world, 3)
    for b in (0, 13, 31):
        alone = build_gym(GymConfig("FrozenLake-v1"), "", 2, [b], 100)
        agent = CuriousAgent(alone.n_states, alone.n_primitives, AgentConfig(k=2, tau_e=30),
                             alone.abstractor, seeds=[b + 7], sensor_key="state",
                             learn_key="state")
        for (a, c) in zip(together, episode_records(agent, alone.world, 3), strict=True):
            for x, y in zip(a, c, strict=True):
                np.testing.assert_array_equal(x[b], y[0])


def test_agents_in_lockstep_on_a_continuous_env_equal_each_alone():
    batch = build_gym(GymConfig("MountainCar-v0", abstract_states=6), "", 2, [4, 5, 6], 100)
    together = episode_records(agent_for(batch, k=2, tau_e=20, tau_z=8), batch.world, 3)
    alone = build_gym(GymConfig("MountainCar-v0", abstract_states=6), "", 2, [5], 100)
    agent = CuriousAgent(alone.n_states, alone.n_primitives, AgentConfig(k=2, tau_e=20, tau_z=8),
                         alone.abstractor, seeds=[8], sensor_key=alone.sensor_key,
                         learn_key=alone.learn_key)
    for (a, c) in zip(together, episode_records(agent, alone.world, 3), strict=True):
        for x, y in zip(a, c, strict=True):
            np.testing.assert_array_equal(x[1], y[0])


def test_env_options_reach_the_env():
    assert build_gym(GymConfig("FrozenLake-v1"), "", 2, [0], 0).n_states == 16
    parts = build_gym(GymConfig("FrozenLake-v1", {"map_name": "8x8"}), "", 2, [0], 0)
    assert parts.n_states == 64 and not parts.continuous
    assert parts.describe("FrozenLake-v1") == ("FrozenLake-v1: discrete observation, 64 "
                                               "states; 2 inSkills over equal divisions of "
                                               "the state index")
    grid = build_gym(GymConfig("Acrobot-v1"), "grid", 3, [0], 0)
    assert grid.describe("Acrobot-v1") == ("Acrobot-v1: continuous observation (6 values), "
                                           "64 abstract states by grid; 3 inSkills over "
                                           "k-means clusters")


def test_terminated_is_the_envs_own_end_not_a_time_limit():
    # 4x4 FrozenLake, not slippery: from 0, down (1) twice reaches 8, right (2) then 9, down 13,
    # right 14, right 15 (the goal); state 5 is a hole
    world = build_gym(GymConfig("FrozenLake-v1", {"is_slippery": False}), "", 2, [0], 0).world
    world.reset(np.array([0]))
    steps = [world.step(np.array([a])) for a in (1, 1, 2, 1, 2, 2)]
    assert [int(s.state[0]) for s in steps] == [4, 8, 9, 13, 14, 15]
    assert [bool(s.terminated[0]) for s in steps] == [False] * 5 + [True]
    assert steps[-1].reward.tolist() == [1.0] and steps[-1].next_start.tolist() == [0]
    world.reset(np.array([0]))
    hole = [world.step(np.array([a])) for a in (2, 1)]  # 1, then 5: a hole ends it
    assert bool(hole[1].terminated[0]) and hole[1].reward.tolist() == [0.0]
    limited = build_gym(GymConfig("FrozenLake-v1", {"is_slippery": False,
                                                    "max_episode_steps": 2}), "", 2, [0], 0)
    limited.world.reset(np.array([0]))
    cut = [limited.world.step(np.array([0])) for _ in range(2)]
    assert cut[1].next_start is not None and not bool(cut[1].terminated[0])  # truncated only


def test_a_users_module_in_the_current_folder_is_found(tmp_path, monkeypatch):
    name = "tactile_test_users_env_module"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent("""
        import gymnasium
        from gymnasium import spaces

        class Corridor(gymnasium.Env):
            def __init__(self, length=5):
                self.observation_space = spaces.Discrete(length)
                self.action_space = spaces.Discrete(2)
            def reset(self, *, seed=None, options=None):
                super().reset(seed=seed)
                self.cell = 0
                return 0, {}
            def step(self, action):
                self.cell = max(0, min(self.observation_space.n - 1,
                                       self.cell + (1 if action else -1)))
                return self.cell, 0.0, False, False, {}

        gymnasium.register("TactileCorridor-v0", entry_point=Corridor)
    """))
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, name, raising=False)
    assert str(tmp_path) not in sys.path
    parts = build_gym(GymConfig(f"{name}:TactileCorridor-v0", {"length": 7}), "", 2, [0], 0)
    assert parts.n_states == 7
    assert str(tmp_path) not in sys.path  # only while importing it
    with pytest.raises(ValueError, match="cannot import the module 'no_such_module_x'"):
        build_gym(GymConfig("no_such_module_x:Env-v0"), "", 2, [0], 0)


@pytest.mark.parametrize(("config", "abstractor", "message"), [
    (GymConfig("Pendulum-v1"), "", r"^--env gym:Pendulum-v1: the action space is Box"),
    (GymConfig("NoSuchEnvAtAll-v0"), "", r"^--env gym:NoSuchEnvAtAll-v0: gymnasium cannot"),
    (GymConfig("FrozenLake-v1", {"bogus": 3}), "", r"^--env-option bogus=3: FrozenLake-v1 "
                                                   r"takes no option 'bogus'"),
    (GymConfig("FrozenLake-v1", abstract_states=8), "", r"^--abstract-states 8: FrozenLake-v1's "
                                                        r"observation is discrete \(16 states\)"),
    (GymConfig("FrozenLake-v1"), "kmeans", r"^--abstractor kmeans: FrozenLake-v1's observation "
                                           r"is discrete"),
    (GymConfig("MountainCar-v0"), "equal-division", r"^--abstractor equal-division: "
                                                    r"MountainCar-v0's observation 'observation' "
                                                    r"is continuous"),
    (GymConfig("MountainCar-v0", abstract_states=20), "grid",
     r"^--abstract-states 20: a grid over a 2-dimensional observation .* take 16 or 25"),
    (GymConfig("MountainCar-v0", abstract_states=501), "",
     r"^--abstract-states 501: kmeans clusters the last 500 observations, so at most 500"),
    (GymConfig("MountainCar-v0", observation_key="pixels"), "",
     r"^--observation-key pixels: MountainCar-v0 has no observation 'pixels'"),
])
def test_errors_name_the_option_and_value(config, abstractor, message):
    with pytest.raises(ValueError, match=message) as caught:
        build_gym(config, abstractor, 2, [0], 0)
    assert "\n" not in str(caught.value)


def test_rollouts_and_picture_leave_the_run_as_it_was(tmp_path):
    def fresh():
        parts = build_gym(GymConfig("MountainCar-v0", abstract_states=8), "", 2, [1], 100)
        return agent_for(parts, k=2, tau_e=30, tau_z=12), parts.world

    agent, world = fresh()
    episode_records(agent, world, 3)
    path = tmp_path / "abstraction.png"
    drawn = draw_abstraction(agent, world, path, rollouts=2, resolution=40)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [s.inskill for s in drawn] == [0, 1] and all(s.rollouts == 2 for s in drawn)
    after_picture = episode_records(agent, world, 2)
    plain, plain_world = fresh()
    episode_records(plain, plain_world, 3)
    for (a, b) in zip(after_picture, episode_records(plain, plain_world, 2), strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
    # "reached" is the inSkills' abstractor labelling an observation of the rollout its own
    for j, runs in enumerate(greedy_rollouts(agent, world, rollouts=3)):
        for rollout in runs:
            labels = agent.abstractor(torch.from_numpy(rollout.observations[1:]).float())
            assert rollout.reached == bool((labels == j).any())
            assert rollout.reached == (int(labels[-1]) == j)  # it stops there
            assert len(rollout.states) == len(rollout.observations) - 1 <= agent.config.tau_z
    cart_pole = build_gym(GymConfig("CartPole-v1"), "", 2, [0], 0)
    lake = build_gym(GymConfig("FrozenLake-v1"), "", 2, [0], 0)
    assert [observation_dims(w) for w in (world, cart_pole.world, lake.world)] == [2, 4, 0]
    with pytest.raises(ValueError, match="this world's is 4-dimensional"):
        draw_abstraction(agent_for(cart_pole, k=2), cart_pole.world, path)
    success = inskill_success(agent, world, rollouts=3)
    assert all(0.0 <= s.success <= 1.0 and set(s.states_reached) <= set(range(8))
               for s in success)


class Rooms(gymnasium.Env):
    """A Dict observation: ``room`` (Discrete(3)) and ``position`` (a Box of 2 values)."""

    def __init__(self) -> None:
        self.observation_space = spaces.Dict({
            "room": spaces.Discrete(3, start=1),
            "position": spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)})
        self.action_space = spaces.Discrete(2)
        self.room = 1

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.room = 1
        return self._observation(), {}

    def _observation(self):
        return {"room": self.room, "position": np.array([self.room / 4, -0.5], np.float32)}

    def step(self, action):
        self.room = min(3, self.room + int(action))
        return self._observation(), 0.0, False, False, {}


gymnasium.register("TactileTestRooms-v0", entry_point=Rooms)


def test_a_dict_observation_is_chosen_by_its_key():
    rooms = build_gym(GymConfig("TactileTestRooms-v0", observation_key="room"), "", 2, [0], 0)
    assert (rooms.continuous, rooms.n_states) == (False, 3)
    world = rooms.world
    assert world.reset(np.array([0])).state.tolist() == [0]  # room 1, gymnasium's start 1
    assert [int(world.step(np.array([1])).state[0]) for _ in range(3)] == [1, 2, 2]
    position = build_gym(GymConfig("TactileTestRooms-v0", observation_key="position",
                                   abstract_states=4), "grid", 2, [0], 0)
    assert position.continuous and position.sensor_key == "position"
    world = position.world
    world.reset(np.array([0]))  # x = 0.25, 0.5, 0.75 over [-1, 1] in two cells: all cell 1
    steps = [world.step(np.array([1])) for _ in range(2)]
    assert [int(s.state[0]) for s in steps] == [2, 2]  # (x cell 1, y cell 0)
    assert steps[0].observation["position"].tolist() == [[0.5, -0.5]]
    assert steps[0].observation["room"].tolist() == [1]


@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "MountainCar-v0", "TactileTestRooms-v0"])
def test_the_lockstep_env_is_a_valid_torchrl_env(env_id):
    from torchrl.envs.utils import check_env_specs

    from tactile_rl.envs.gym.lockstep_env import GymnasiumBatch

    check_env_specs(GymnasiumBatch([gymnasium.make(env_id) for _ in range(3)], [0, 1, 2]))
