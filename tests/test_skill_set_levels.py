"""The levels of ``reproduce pretrained --check``: bit-exact, behaviourally equal, different."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
import torch

from tactile_rl.trainers.checkpoint import load_checkpoint, save_checkpoint
from tactile_rl.trainers.experiments import pretrained
from tactile_rl.trainers.experiments.skill_set_levels import (
    BIT_EXACT,
    DIFFERENT,
    EQUAL,
    judge,
    matched_inskills,
    rewards_agree,
)

TRACKED = Path(__file__).resolve().parents[1] / "checkpoints" / "pretrained"
PAPER = TRACKED / "finger-paper.pt"  # inSkills: slide, tap, tap, free, tap


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    pretrained.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_a_finger_set_with_one_inskills_q_zeroed_is_different_and_check_exits_1(
        monkeypatch, capsys):
    altered = load_checkpoint(PAPER)
    altered["agent"]["q"][0, 1] = 0.0  # I2 (tap) has learned nothing
    # ``--check`` regenerates; here the "regenerated" set is the altered one (no 5-min run).
    monkeypatch.setattr(pretrained, "skill_set", lambda release: altered)
    assert pretrained.run(parse("--only", "finger-paper", "--check", "--workers", "1",
                                "--out", str(TRACKED))) == 1
    out = capsys.readouterr().out
    assert "finger-paper" in out and ": different" in out
    assert "the greedy value of I2 differs by more than 20%" in out
    assert "DIFFERS from" in out and "/agent/q: tensors differ" in out
    assert out.rstrip().endswith("1 skill sets: 0 bit-exact, 0 behaviourally equal, 1 different")


def test_a_finger_set_whose_inskill_found_another_skill_is_different(tmp_path):
    altered = load_checkpoint(PAPER)
    means = altered["agent"]["abstractor.means"]
    means[3] = means[0] + 0.5  # I4's cluster (free) moves next to I1's (slide)
    save_checkpoint(tmp_path / "finger-paper.pt", altered, compress=True)
    verdict = judge(tmp_path / "finger-paper.pt", PAPER, episodes=10)
    assert verdict.level == DIFFERENT
    assert any(d.startswith("a matched inSkill found another skill") and "free" in d
               for d in verdict.differences), verdict.differences


def test_the_tracked_file_is_bit_exact_and_a_chain_walk_set_has_no_behavioural_level(tmp_path):
    assert judge(PAPER, PAPER).level == BIT_EXACT
    altered = load_checkpoint(TRACKED / "chain-walk-k4.pt")
    altered["agent"]["q"][0, 0, 0, 0] += 1e-12
    save_checkpoint(tmp_path / "chain-walk-k4.pt", altered, compress=True)
    verdict = judge(tmp_path / "chain-walk-k4.pt", TRACKED / "chain-walk-k4.pt")
    assert verdict.level == DIFFERENT and "must be bit-exact" in verdict.differences[0]


def test_inskills_are_matched_by_their_means_whatever_their_order():
    means = torch.tensor([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    assert matched_inskills(means[[2, 0, 1]] + 0.1, means) == [2, 0, 1]
    assert matched_inskills(means, means) == [0, 1, 2]


def test_rewards_agree_within_the_ci_of_their_difference():
    same, text = rewards_agree([1.0, 2.0, 1.0, 2.0], [2.0, 1.0, 2.0, 1.0])
    assert same and "difference +0.00" in text
    # means 1.5 and 4.5, standard error of the difference 0.41: far outside +-0.80
    far, text = rewards_agree([1.0, 2.0, 1.0, 2.0], [4.0, 5.0, 4.0, 5.0])
    assert not far and "95% CI +-0.80" in text


@pytest.mark.slow
def test_one_float32_ulp_in_one_observation_is_behaviourally_equal(tmp_path):
    # What this kind of machine (AMD EPYC, avx512) makes of finger-paper: one buffer entry
    # one float32 ulp away (docs/pretrained.md#across-machines). Runs the evaluation (10
    # episodes with each set).
    altered = load_checkpoint(PAPER)
    buffer = altered["agent"]["abstractor.buffer._extra_state"]["observations"]
    value = torch.tensor(float(buffer[64, 1]), dtype=torch.float32)
    buffer[64, 1] = float(torch.nextafter(value, torch.tensor(1.0)))
    save_checkpoint(tmp_path / "finger-paper.pt", altered, compress=True)
    verdict = judge(tmp_path / "finger-paper.pt", PAPER, episodes=10)
    assert verdict.level == EQUAL, verdict.line()
    assert any(f.startswith("task reward") for f in verdict.figures)
