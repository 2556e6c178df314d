"""The one run loop: its callbacks, states_covered, the checkpoint's kind, the env registry's
sections, and a task on the env's own reward, on a gymnasium env defined here."""

from __future__ import annotations

import csv
import dataclasses
import json

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces

from tactile_rl.agent import AgentConfig
from tactile_rl.trainers import run_loop
from tactile_rl.trainers.checkpoint import load_checkpoint
from tactile_rl.trainers.cli import main
from tactile_rl.trainers.env_registry import ENTRIES, SECTIONS, entry_of
from tactile_rl.trainers.exploitation import ExploitConfig, exploit, exploitation_spec
from tactile_rl.trainers.exploration import exploration_spec, explore
from tactile_rl.trainers.run import EXPLORATION, checkpoint_kind, read_metrics
from tactile_rl.trainers.run_config import RunConfig


class Corridor(gymnasium.Env):
    """States 0..n-1 in a row, the episode starting at 0; action 1 moves right, 0 left (a
    wall at 0). Reaching n-1 ends the episode (terminated) with reward 1; every other step
    costs ``step_cost``."""

    def __init__(self, n: int = 6, step_cost: float = 0.0) -> None:
        self.n, self.step_cost = n, step_cost
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(2)
        self.position = 0
        self.terminations = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = 0
        return self.position, {}

    def step(self, action):
        self.position = max(0, min(self.n - 1, self.position + (1 if action == 1 else -1)))
        done = self.position == self.n - 1
        self.terminations += int(done)
        return self.position, (1.0 if done else -self.step_cost), done, False, {}


gymnasium.register(id="TestCorridor-v0", entry_point=Corridor, max_episode_steps=200)


class Recorder(run_loop.Callback):
    """Every hook call, in order, and the states each episode visited."""

    fields = ("recorded",)

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.visited: list[set[int]] = []

    def on_start(self, run):
        self.calls.append("start")

    def around_episode(self, run, episode):
        self.calls.append(f"episode {episode}")
        return super().around_episode(run, episode)

    def on_episode(self, run, result, row):
        record = result.record.agent(0)
        self.visited.append({record.start_state, *record.visited})
        row["recorded"] = len(self.visited)

    def on_checkpoint(self, run, episode):
        self.calls.append(f"checkpoint {episode}")

    def on_end(self, run):
        self.calls.append("end")

    def close(self, run):
        self.calls.append("close")


def test_callbacks_are_called_in_order_and_fill_their_columns(tmp_path):
    recorder = Recorder()
    config = RunConfig(episodes=4, checkpoint_every=2, agent=AgentConfig(k=2))
    explore(config, tmp_path / "run", callbacks=[recorder])
    assert recorder.calls == ["start", "episode 1", "episode 2", "checkpoint 2", "episode 3",
                              "episode 4", "checkpoint 4", "end", "close"]
    rows = read_metrics(tmp_path / "run" / "metrics.csv")
    assert [r["recorded"] for r in rows] == ["1", "2", "3", "4"]
    # states_covered: the union of the states each episode visited, counted independently
    union: set[int] = set()
    for row, visited in zip(rows, recorder.visited, strict=True):
        union |= visited
        assert int(row["states_covered"]) == len(union)


def test_a_failing_run_still_closes_its_callbacks(tmp_path):
    class Failing(Recorder):
        def on_episode(self, run, result, row):
            raise RuntimeError("boom")

    failing = Failing()
    with pytest.raises(RuntimeError, match="boom"):
        explore(RunConfig(episodes=2, agent=AgentConfig(k=2)), tmp_path / "run",
                callbacks=[failing])
    assert failing.calls[-1] == "close" and "end" not in failing.calls


def test_states_covered_and_the_checkpoint_survive_a_resume(tmp_path):
    config = RunConfig(episodes=6, checkpoint_every=3, seed=4, agent=AgentConfig(k=2))
    explore(config, tmp_path / "whole")
    explore(dataclasses.replace(config, episodes=3), tmp_path / "split")
    explore(config, tmp_path / "split", resume=True)
    whole = (tmp_path / "whole" / "metrics.csv").read_text()
    assert whole == (tmp_path / "split" / "metrics.csv").read_text()
    a, b = (load_checkpoint(tmp_path / name / "last.pt") for name in ("whole", "split"))
    assert torch.equal(a["covered"], b["covered"])
    assert a["kind"] == EXPLORATION and checkpoint_kind(a) == EXPLORATION


def test_a_run_in_memory_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    done = run_loop.run(exploration_spec(RunConfig(episodes=2, agent=AgentConfig(k=2))))
    assert [r["episode"] for r in done.rows] == [1, 2] and list(tmp_path.iterdir()) == []


def test_the_csv_logger_gets_every_numeric_metric(tmp_path):
    explore(RunConfig(episodes=3, agent=AgentConfig(k=2)), tmp_path / "run",
            callbacks=[run_loop.LoggerCallback("csv")])
    logged = list((tmp_path / "run" / "logs").rglob("states_covered.csv"))
    assert len(logged) == 1
    rows = read_metrics(tmp_path / "run" / "metrics.csv")
    with logged[0].open() as handle:
        values = [line.strip().split(",") for line in handle if line.strip()]
    assert [float(v) for _, v in values] == [float(r["states_covered"]) for r in rows]


@pytest.mark.parametrize("env", ["chain-walk", "finger-sim", "gym:TestCorridor-v0"])
def test_config_json_holds_the_sections_of_its_env_only(env):
    config = RunConfig(env=env)
    values = config.to_dict()
    assert {s for s in SECTIONS if s in values} == set(entry_of(env).sections)
    assert RunConfig.from_dict(json.loads(json.dumps(values))) == config
    every_section = {**dataclasses.asdict(config)}  # as runs made before the registry wrote it
    assert RunConfig.from_dict(json.loads(json.dumps(every_section))) == config


def test_every_registry_entry_names_a_factory_that_exists():
    import importlib

    for entry in ENTRIES.values():
        module, _, name = entry.factory.partition(":")
        assert callable(getattr(importlib.import_module(module), name)), entry.name
    with pytest.raises(ValueError, match="--env must be one of chain-walk"):
        entry_of("chainwalk")


def test_a_gym_run_speaks_of_states_not_of_a_chain(tmp_path, capsys):
    assert main(["explore", "--env", "gym:TestCorridor-v0", "--episodes", "3",
                 "--inskills", "2", "--quiet", "--run-dir", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "chain" not in out and "of 6 states visited" in out
    header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "states_covered" in header and "furthest_state" not in header
    assert set(json.loads((tmp_path / "run" / "config.json").read_text())) >= {"gym"}
    assert "chain_walk" not in json.loads((tmp_path / "run" / "config.json").read_text())


def value_iteration_policy(n: int, step_cost: float, gamma: float) -> np.ndarray:
    """The corridor's optimal action per state, by value iteration on its known MDP."""
    v = np.zeros(n)
    for _ in range(500):
        q = np.zeros((n, 2))
        for s in range(n - 1):
            for a in range(2):
                s2 = max(0, min(n - 1, s + (1 if a == 1 else -1)))
                r = 1.0 if s2 == n - 1 else -step_cost
                q[s, a] = r + (0.0 if s2 == n - 1 else gamma * v[s2])
        v = q.max(axis=1)
    return q[: n - 1].argmax(axis=1)


def test_env_reward_learns_the_envs_own_task_from_scratch():
    config = ExploitConfig(task="env-reward", env="gym:TestCorridor-v0", episodes=12,
                           agent_options={"tau_e": 40, "gamma": 0.9})
    done = run_loop.run(exploitation_spec(config))
    agent, rows = done.agent, done.rows
    ex_skill = agent.layout.ex_skill(0)
    greedy = agent.policy[0, ex_skill, :5].numpy()  # the non-terminal states
    np.testing.assert_array_equal(greedy, value_iteration_policy(6, 0.0, 0.9))
    # the exSkill's goal is the env's termination: every terminal step counted once
    env = done.world.env.members[0].unwrapped  # type: ignore[attr-defined]
    assert sum(int(r["goals"]) for r in rows) == env.terminations > 0
    assert sum(r["external_reward"] for r in rows) == pytest.approx(env.terminations)


def test_env_reward_with_skills_and_a_mismatched_env(tmp_path):
    gymnasium.register(id="TestCorridor8-v0", entry_point=lambda: Corridor(n=8))
    explore(RunConfig(env="gym:TestCorridor-v0", episodes=3, agent=AgentConfig(k=2)),
            tmp_path / "run")
    rows = exploit(ExploitConfig(task="env-reward", episodes=3,
                                 skills=str(tmp_path / "run" / "last.pt"),
                                 ex_skill_actions="primitives+explorer+inskills"))
    assert len(rows) == 3
    with pytest.raises(ValueError, match=r"learned on gym:TestCorridor-v0 with 6 states and 2 "
                                         r"primitives; gym:TestCorridor8-v0 has 8 states"):
        exploit(ExploitConfig(task="env-reward", env="gym:TestCorridor8-v0", episodes=1,
                              skills=str(tmp_path / "run" / "last.pt")))


def test_exploit_takes_a_run_folder_and_explores_agent_options(tmp_path, capsys):
    assert main(["explore", "--env", "gym:TestCorridor-v0", "--episodes", "2", "--inskills",
                 "2", "--quiet", "--run-dir", str(tmp_path / "run")]) == 0
    assert main(["exploit", "--task", "env-reward", "--skills", str(tmp_path / "run"),
                 "--episodes", "2", "--tau-e", "7", "--quiet",
                 "--run-dir", str(tmp_path / "task")]) == 0
    assert "2 task episodes" in capsys.readouterr().out
    saved = json.loads((tmp_path / "task" / "config.json").read_text())
    assert saved["agent_options"] == {"tau_e": 7}
    with (tmp_path / "task" / "metrics.csv").open() as handle:
        assert len(list(csv.DictReader(handle))) == 2


@pytest.mark.parametrize("env", ["MountainCar-v0", "CartPole-v1"])
def test_a_continuous_run_ends_with_its_picture_and_the_inskills_success(tmp_path, capsys, env):
    assert main(["explore", "--env", f"gym:{env}", "--abstract-states", "9", "--episodes", "2",
                 "--inskills", "2", "--tau-e", "15", "--tau-z", "5", "--quiet",
                 "--run-dir", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "of 9 states visited" in out and "reach their own clusters: I1 " in out
    assert (tmp_path / "run" / "abstraction.png").stat().st_size > 5000


class NanAfter(Corridor):
    """A corridor with a continuous observation that turns NaN at its fourth step."""

    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Box(-1.0, 10.0, shape=(2,), dtype=np.float32)
        self.steps = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        position, reward, done, truncated, info = super().step(action)
        self.steps += 1
        value = np.nan if self.steps >= 4 else float(position)
        return np.array([value, 0.0], dtype=np.float32), reward, done, truncated, info


gymnasium.register(id="TestNanAfter-v0", entry_point=NanAfter)


def test_an_env_observation_that_is_not_finite_stops_the_run_naming_step_and_key(tmp_path,
                                                                                 capsys):
    assert main(["explore", "--env", "gym:TestNanAfter-v0", "--abstract-states", "4",
                 "--episodes", "2", "--inskills", "2", "--quiet",
                 "--run-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "observation 'observation' is not finite" in err[0]
    assert "after its step 4 in member(s) 0" in err[0]


def test_gym_runs_are_named_by_their_options_and_a_resume_names_the_option(tmp_path, capsys,
                                                                           monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["explore", "--env", "gym:FrozenLake-v1", "--env-option", "map_name=8x8",
                 "--episodes", "2", "--quiet"]) == 0
    assert main(["explore", "--env", "gym:FrozenLake-v1", "--episodes", "2", "--quiet"]) == 0
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [
        "gym-FrozenLake-v1-k4-seed0", "gym-FrozenLake-v1-map_name=8x8-k4-seed0"]
    capsys.readouterr()
    assert main(["explore", "--env", "gym:FrozenLake-v1", "--env-option", "map_name=4x4",
                 "--run-dir", "runs/gym-FrozenLake-v1-map_name=8x8-k4-seed0", "--resume"]) == 2
    assert "gym.options.map_name (--env-option map_name=...) is '8x8' in the run, '4x4' now" \
        in capsys.readouterr().err


def test_continuous_skills_on_an_env_with_another_observation_name_both_envs(tmp_path):
    explore(RunConfig(env="gym:MountainCar-v0", episodes=1, agent=AgentConfig(k=2, tau_e=10),
                      gym=None), tmp_path / "car")
    with pytest.raises(ValueError, match=r"learned on gym:MountainCar-v0, whose observation "
                                         r"gym:Acrobot-v1's does not match"):
        exploit(ExploitConfig(task="env-reward", env="gym:Acrobot-v1", episodes=1,
                              skills=str(tmp_path / "car" / "last.pt")))


def test_a_failing_setup_still_closes_every_callback(tmp_path):
    class FailingSetup(Recorder):
        def setup(self, run_dir):
            raise RuntimeError("no log here")

    first, failing = Recorder(), FailingSetup()
    with pytest.raises(RuntimeError, match="no log here"):
        explore(RunConfig(episodes=1, agent=AgentConfig(k=2)), tmp_path / "run",
                callbacks=[first, failing])
    assert first.calls == ["close"] and failing.calls == ["close"]
