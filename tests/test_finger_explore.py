"""Curious exploration on the simulated finger: the world, the CLI, exact resume, the swap."""

from __future__ import annotations

import argparse
import dataclasses
import re

import numpy as np
import pytest
import torch

from tactile_rl.agent import AgentConfig
from tactile_rl.envs.finger.scripted import MOVEMENTS
from tactile_rl.envs.finger.surface_names import surface_name
from tactile_rl.envs.finger_observer import nearest_movements
from tactile_rl.envs.finger_world import FingerWorldConfig
from tactile_rl.trainers.checkpoint import load_checkpoint, save_checkpoint
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.options.explore import add_arguments
from tactile_rl.trainers.run import read_metrics
from tactile_rl.trainers.run_config import RunConfig, config_from_args
from tactile_rl.trainers.stabilisation import (
    explorer_greedy_from,
    explorer_takeover_from,
    first_all_below,
    names_settled_from,
    reward_mean_below_r_x_from,
    rewards_below_r_x_from,
    stabilisation,
    takeover_from,
)

QUICK_WORLD = FingerWorldConfig(calibration_repetitions=3)


def finger_config(episodes: int, **changes) -> RunConfig:
    values = {"env": "finger-sim", "episodes": episodes, "seed": 3, "checkpoint_every": 2,
              "agent": AgentConfig.finger(tau_e=8, tau_z=8), "finger": QUICK_WORLD, **changes}
    return RunConfig(**values)


def flat_tensors(tree, prefix=""):
    if isinstance(tree, torch.Tensor):
        yield prefix, tree
    elif isinstance(tree, dict):
        for key, value in tree.items():
            yield from flat_tensors(value, f"{prefix}/{key}")
    elif isinstance(tree, (list, tuple)):
        for i, value in enumerate(tree):
            yield from flat_tensors(value, f"{prefix}/{i}")


def test_surface_names_accept_hyphens_and_reject_unknown_ones():
    assert surface_name("coarse-textile") == "coarse_textile"
    assert FingerWorldConfig(surface="fine-textile").surface == "fine_textile"
    with pytest.raises(ValueError, match="surface must be one of"):
        FingerWorldConfig(surface="velvet")
    with pytest.raises(ValueError, match="channels"):
        FingerWorldConfig(channels=(1, 1, 2))
    with pytest.raises(ValueError, match="calibration_repetitions"):
        FingerWorldConfig(calibration_repetitions=0)


def test_the_world_gives_spectra_and_continues_bit_exactly_from_its_state(tmp_path,
                                                                          quick_finger_world):
    world = quick_finger_world(seed=5)
    assert len(world.channels) == 3 and world.num_features == 3 * 63
    assert world.movement_references.shape == (3, world.num_features)
    names, _ = nearest_movements(world.movement_references, world.movement_references)
    assert names == ["free", "tap", "slide"]
    one = np.array([0])
    first = world.reset(one)
    assert 0 <= first.state[0] < 36 and first.observation["spectrum"].shape == (1, 189)
    for action in range(5):
        world.step(np.array([action]))
    save_checkpoint(tmp_path / "w.pt", {"world": world.state_dict()})  # weights_only-safe
    # A checkpoint is taken between episodes: the next call is a reset, whose filter
    # continues the saved stream.
    ahead = ([world.reset(one)] + [world.step(np.array([a % 8])) for a in range(4)]
             + [world.reset(one), world.step(np.array([2]))])
    other = quick_finger_world(seed=99)
    other.load_state_dict(load_checkpoint(tmp_path / "w.pt")["world"])
    again = ([other.reset(one)] + [other.step(np.array([a % 8])) for a in range(4)]
             + [other.reset(one), other.step(np.array([2]))])
    for a, b in zip(ahead, again, strict=True):
        assert a.state.tolist() == b.state.tolist()
        assert torch.equal(a.observation["spectrum"], b.observation["spectrum"])


def test_resume_equals_an_uninterrupted_finger_run(tmp_path):
    explore(finger_config(6), tmp_path / "straight")
    explore(finger_config(3), tmp_path / "split")
    explore(finger_config(6), tmp_path / "split", resume=True)
    straight = load_checkpoint(tmp_path / "straight" / "last.pt")
    split = load_checkpoint(tmp_path / "split" / "last.pt")
    tensors_a, tensors_b = dict(flat_tensors(straight)), dict(flat_tensors(split))
    assert tensors_a.keys() == tensors_b.keys() and len(tensors_a) > 10
    assert any(key.startswith("/world/env/base_env/env/_extra_state") for key in tensors_a)
    assert any(key.startswith("/world/env/transform/filter_state") for key in tensors_a)
    for key, value in tensors_a.items():
        assert torch.equal(value, tensors_b[key]), key
    assert straight["agent"]["_extra_state"]["generators"] == \
        split["agent"]["_extra_state"]["generators"]
    assert ((tmp_path / "straight" / "metrics.csv").read_text()
            == (tmp_path / "split" / "metrics.csv").read_text())
    rows = read_metrics(tmp_path / "straight" / "metrics.csv")
    assert [int(r["episode"]) for r in rows] == list(range(1, 7))
    assert all(sum(map(int, r["cluster_counts"].split(";"))) == 8 for r in rows)


def test_the_autoencoder_swap_runs_and_is_recorded(tmp_path):
    config = finger_config(3, abstractor="autoencoder")
    agent = explore(config, tmp_path)
    assert agent.abstractor.kind == "autoencoder" and bool(agent.abstractor.trained)
    checkpoint = load_checkpoint(tmp_path / "last.pt")
    assert checkpoint["abstractor"] == "autoencoder"
    assert RunConfig.from_dict(checkpoint["config"]) == config


def test_bad_abstractor_for_the_env_is_named():
    with pytest.raises(ValueError, match="abstractor must be one of kmeans, autoencoder"):
        RunConfig(env="finger-sim", abstractor="equal-division")
    with pytest.raises(ValueError, match="abstractor must be one of equal-division"):
        RunConfig(abstractor="kmeans")


def test_cli_quick_finger_exploration_and_resume(tmp_path, tactile_rl_here):
    run = tmp_path / "run"
    done = tactile_rl_here("explore", "--env", "finger-sim", "--surface", "coarse-textile",
                           "--inskills", "5", "--quick", "--run-dir", str(run), "--quiet",
                           cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "5 episodes" in done.stdout and "coarse_textile" in done.stdout
    assert re.search(r"the explorer took over \(the inSkills stabilised\) from episode \d+|"
                     r"the inSkills did not stabilise \(the explorer did not take over\)",
                     done.stdout) and "never" not in done.stdout
    for row in read_metrics(run / "metrics.csv"):
        assert 0 <= int(row["explorer_steps"]) <= 20
        assert set(row["inskill_names"].split(";")) <= set(MOVEMENTS)
        assert len(row["inskill_names"].split(";")) == 5
    saved = RunConfig.from_dict(load_checkpoint(run / "last.pt")["config"])
    assert saved.agent == AgentConfig.finger()  # Table 1: k 5, r_x 0.2, w_f 0, tau 20
    assert saved.agent.r_x == 0.2 and saved.agent.model.w_f == 0.0 and saved.agent.tau_e == 20
    assert saved.finger.calibration_repetitions == 4 and saved.abstractor_kind == "kmeans"
    more = tactile_rl_here("explore", "--env", "finger-sim", "--quick", "--episodes", "7",
                           "--run-dir", str(run), "--quiet", "--resume", cwd=tmp_path)
    assert more.returncode == 0, more.stderr
    assert len(read_metrics(run / "metrics.csv")) == 7


def test_finger_fields_need_the_finger_env(tmp_path):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    with pytest.raises(ValueError, match="--surface: finger options"):
        config_from_args(parser.parse_args(["--surface", "paper"]))
    with pytest.raises(ValueError, match="--n-states: chain-walk options"):
        config_from_args(parser.parse_args(["--env", "finger-sim", "--n-states", "9"]))
    config = config_from_args(parser.parse_args(["--env", "finger-sim", "--w-f", "0.3"]))
    assert config.agent.model.w_f == 0.3 and config.agent.k == 5
    assert dataclasses.replace(config.agent, model=AgentConfig.finger().model) == \
        AgentConfig.finger()


def test_stabilisation_measures_on_constructed_metrics():
    rewards = [(0.3, 0.1), (0.1, 0.1), (0.25, 0.0), (0.1, 0.19), (0.0, 0.05)]
    greedy = ["I1", "X", "I2", "X", "X"]
    rows = [{"episode": str(e + 1), "intrinsic_reward_0": repr(a),
             "intrinsic_reward_1": repr(b), "progressor_greedy": g}
            for e, ((a, b), g) in enumerate(zip(rewards, greedy, strict=True))]
    assert first_all_below(rows, 2, 0.2) == 2
    assert rewards_below_r_x_from(rows, 2, 0.2) == 4
    assert rewards_below_r_x_from(rows[:3], 2, 0.2) is None
    assert explorer_greedy_from(rows) == 4


def test_the_explorer_takeover_on_a_hand_made_series():
    # 12 episodes of tau_e = 20 steps: inSkill learning, then the explorer takes over from
    # episode 5 with one short exception (episode 9), as the paper describes Figure 9.
    steps = [0, 4, 0, 10, 20, 20, 16, 20, 0, 20, 20, 18]
    rows = [{"episode": str(e + 1), "explorer_steps": str(s), "intrinsic_reward_0": "0.1",
             "progressor_greedy": "X", "inskill_names": "tap;free"}
            for e, s in enumerate(steps)]
    share = [s / 20 for s in steps]
    # Trailing 4-episode means: 0.425 at episode 5, then 0.625 (episodes 3-6) and >= 0.7.
    assert takeover_from(share, range(1, 13), window=4) == 6
    assert takeover_from(share, range(1, 13), window=4, threshold=0.9) is None
    assert takeover_from(share, range(1, 13), window=1) == 10  # no exception tolerated
    assert takeover_from(share[:4], range(1, 5), window=4) is None  # never took over
    assert explorer_takeover_from(rows, tau_e=20, window=4) == 6
    # The default window (10) averages over the episodes so far at the start: 3.5 / 7 = 0.5
    # at episode 7, 0.45 at episode 6.
    assert explorer_takeover_from(rows, tau_e=20) == 7
    with pytest.raises(ValueError, match="window"):
        takeover_from(share, range(1, 13), window=0)
    rows[6]["inskill_names"] = "tap;tap"
    assert names_settled_from(rows) == 8
    measures = stabilisation(rows, 1, 0.2, 20)
    assert measures["explorer_share"] == share and measures["rewards_below_r_x_from"] == 1
    # Metrics written before explorer_steps existed: no takeover, a clear error if asked.
    old = [{k: v for k, v in r.items() if k != "explorer_steps"} for r in rows]
    assert stabilisation(old, 1, 0.2, 20)["explorer_takeover_from"] is None
    with pytest.raises(ValueError, match="explorer_steps"):
        explorer_takeover_from(old, tau_e=20)


def test_the_reward_criterion_with_short_exceptions_on_a_hand_made_series():
    # Two inSkills, r_x = 0.2: the largest reward per episode is 0.5, 0.3, 0.1, 0.1, 0.45
    # (a single exception), 0.1, 0.1, 0.1.
    largest = [0.5, 0.3, 0.1, 0.1, 0.45, 0.1, 0.1, 0.1]
    rows = [{"episode": str(e + 1), "intrinsic_reward_0": str(v), "intrinsic_reward_1": "0.05"}
            for e, v in enumerate(largest)]
    assert rewards_below_r_x_from(rows, 2, 0.2) == 6  # every episode below: after the 0.45
    # Trailing 3-episode means: 0.5, 0.4, 0.3, 0.167, 0.217, 0.217, 0.217, 0.1 -> from
    # episode 8; with 4: 0.5, 0.4, 0.3, 0.25, 0.2375, 0.1875, 0.1875, 0.1875 -> from 6.
    assert reward_mean_below_r_x_from(rows, 2, 0.2, window=3) == 8
    assert reward_mean_below_r_x_from(rows, 2, 0.2, window=4) == 6
    assert reward_mean_below_r_x_from(rows, 2, 0.05) is None
