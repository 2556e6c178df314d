"""The released skill sets: tracked, regenerated bit-exactly, loadable by the task agents."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tactile_rl.abstractors import make_abstractor
from tactile_rl.agent import CuriousAgent
from tactile_rl.agent.skills import load_skills
from tactile_rl.envs.finger.scripted import MOVEMENTS
from tactile_rl.markov_model import AugmentedMarkovModel
from tactile_rl.trainers.checkpoint import load_checkpoint, records, save_checkpoint
from tactile_rl.trainers.experiments import pretrained
from tactile_rl.trainers.run_config import RunConfig

ROOT = Path(__file__).resolve().parents[1]
TRACKED = ROOT / "checkpoints" / "pretrained"


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    pretrained.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_every_release_is_tracked_and_small():
    files = {p.stem: p for p in TRACKED.glob("*.pt")}
    assert sorted(files) == sorted(pretrained.releases())
    assert all(p.stat().st_size < 600_000 for p in files.values())
    assert (TRACKED.parent / "README.md").is_file()


def test_regenerating_a_release_gives_the_tracked_file(tmp_path):
    assert pretrained.run(parse("--only", "chain-walk-k4", "--out", str(tmp_path))) == 0
    made, tracked = tmp_path / "chain-walk-k4.pt", TRACKED / "chain-walk-k4.pt"
    assert records(made) == records(tracked)  # torch.save's own bytes
    assert made.read_bytes() == tracked.read_bytes()  # and the file's (the same zlib)


def test_check_passes_on_the_tracked_file_and_names_what_differs(tmp_path, capsys):
    assert pretrained.run(parse("--only", "chain-walk-k4", "--check",
                                "--out", str(TRACKED))) == 0
    assert "matches" in capsys.readouterr().out
    altered = load_checkpoint(TRACKED / "chain-walk-k4.pt")
    altered["agent"]["model.entry_values"][0, 1] = 0.5  # one transition's p
    save_checkpoint(tmp_path / "chain-walk-k4.pt", altered, compress=True)
    assert pretrained.run(parse("--only", "chain-walk-k4", "--check",
                                "--out", str(tmp_path))) == 1
    out = capsys.readouterr().out
    assert "DIFFERS" in out and "/agent/model.entry_values: tensors differ" in out


def test_a_released_finger_skill_set_loads_into_a_task_agent():
    checkpoint = load_checkpoint(TRACKED / "finger-coarse-textile.pt")
    assert tuple(checkpoint) == pretrained.SKILL_SET_KEYS
    config = RunConfig.from_dict(checkpoint["config"])
    assert config.env == "finger-sim" and config.agent.k == 5
    assert (config.episodes, config.seed, config.finger.surface) == (100, 0, "coarse_textile")
    assert config == pretrained.release_config(pretrained.releases()["finger-coarse-textile"])
    assert checkpoint["episode"] == 100 and checkpoint["abstractor"] == "kmeans"
    assert set(checkpoint["skill_set"]["inskill_names"]) == set(MOVEMENTS)
    # The task agent adds an exSkill; the skill set fills its inSkills, model and abstractor.
    abstractor = make_abstractor("kmeans", 5, num_features=189, seed=0)
    agent = CuriousAgent(36, 8, config.agent, abstractor, n_ex_skills=1)
    load_skills(agent, checkpoint["agent"])
    saved = checkpoint["agent"]
    assert torch.equal(agent.model.p, AugmentedMarkovModel.saved(saved).p)
    assert torch.equal(agent.policy[:, :7], saved["policy"])
    assert torch.equal(agent.abstractor.centres(), saved["abstractor.means"])
    assert len(agent.abstractor.buffer) == 500  # the k-means keeps learning from its buffer


@pytest.mark.parametrize("k", [pytest.param(4, marks=pytest.mark.slow), 7, 10])
def test_a_released_chain_walk_skill_set_runs_the_goal_task(tmp_path, k, tactile_rl_here):
    argv = ["exploit", "--skills", str(TRACKED / f"chain-walk-k{k}.pt"), "--task", "chain-goal",
            "--episodes", "2", "--run-dir", str(tmp_path / "run")]
    if k == 4:  # once as its own process, as a user runs it; the others in this one
        result = subprocess.run([sys.executable, "-m", "tactile_rl.trainers.cli", *argv],
                                cwd=tmp_path, capture_output=True, text=True, timeout=300,
                                env={**os.environ, "PYTHONPATH": str(ROOT)})
    else:
        result = tactile_rl_here(*argv, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "2 task episodes" in result.stdout
    config = RunConfig.from_dict(load_checkpoint(TRACKED / f"chain-walk-k{k}.pt")["config"])
    assert (config.env, config.agent.k, config.episodes) == ("chain-walk", k, 200)
