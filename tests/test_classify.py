"""The surface-classification task (section 3.2.3): references, the task world, exploit, fig12."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from tactile_rl.agent import AgentConfig
from tactile_rl.envs.finger.scripted import MOVEMENTS, record_scripted
from tactile_rl.envs.finger.surfaces import SURFACES
from tactile_rl.envs.finger_observer import stream_spectra
from tactile_rl.envs.finger_task import (
    CLASSES,
    SurfaceClassificationWorld,
    nearest_class,
    scripted_recordings,
    slide_class,
    slide_recordings,
    surface_references,
)
from tactile_rl.envs.finger_world import FingerWorldConfig
from tactile_rl.markov_model import AugmentedMarkovModel
from tactile_rl.trainers.checkpoint import load_checkpoint, save_checkpoint
from tactile_rl.trainers.exploitation import ExploitConfig, exploit, task_agent
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.transforms.spectrum import SpectrumConfig

REPETITIONS = 3
"""Scripted repetitions behind the references and the tiny skill set's calibration."""
WORLD = FingerWorldConfig(calibration_repetitions=REPETITIONS)
# One xdist worker runs the module: its recordings and skill set are made once.
pytestmark = pytest.mark.xdist_group("classify")
EACH_SURFACE = [surface if surface == "paper" else pytest.param(surface, marks=pytest.mark.slow)
                for surface in SURFACES]
"""Every surface; make test-fast takes paper only."""


@pytest.fixture(scope="module")
def cache(recordings_cache) -> Path:
    """Recordings of every surface, made once (in this process's recordings cache)."""
    scripted_recordings(REPETITIONS, 0, recordings_cache)
    return recordings_cache


@pytest.fixture(scope="module")
def skill_set(tmp_path_factory, cache) -> Path:
    """A tiny finger skill set: 3 curious episodes on the coarse textile."""
    run = tmp_path_factory.mktemp("skills")
    explore(RunConfig(env="finger-sim", episodes=3, seed=1, checkpoint_every=3,
                      agent=AgentConfig.finger(), finger=WORLD), run)
    return run / "last.pt"


def test_classes_are_free_tap_and_a_slide_per_surface():
    assert CLASSES[:2] == ("free", "tap") and len(CLASSES) == 2 + len(SURFACES)
    assert CLASSES[slide_class("coarse-textile")] == "slide coarse-textile"
    assert slide_class("grating320") == 2


@pytest.mark.parametrize("surface", EACH_SURFACE)
def test_a_new_slide_recording_is_that_surfaces_slide_and_free_and_tap_are_not(surface, cache):
    recordings = scripted_recordings(REPETITIONS, 0, cache)
    config = SpectrumConfig(channels=(8, 9, 10), log=True, flatten=True)
    references = surface_references(recordings, config)
    assert references.shape == (7, 189) and references.dtype == torch.float64
    if surface == "paper":  # deterministic: recorded afresh (no cache) they are the same
        again = surface_references({**recordings, surface: record_scripted(surface, REPETITIONS)},
                                   config)
        assert torch.equal(references, again)
    held_out = record_scripted(surface, 2, seed=11)  # another seed: unseen windows
    predicted = nearest_class(stream_spectra(held_out, config), references).numpy()
    for movement, expected in (("slide", slide_class(surface)), ("free", 0), ("tap", 1)):
        windows = held_out.label == MOVEMENTS.index(movement)
        assert (predicted[windows] == expected).all(), (movement, predicted[windows])


@pytest.mark.parametrize("surface", EACH_SURFACE)
def test_the_task_references_know_a_primitive_slide_from_the_ramp_slide(surface, cache):
    # The task's slide references are slides made by the finger's own extend primitives: a
    # new one (another seed) is that surface's slide; the scripted free and tap are still free
    # and tap; the recorder's steady ramp slide, quieter than any primitive slide, is not a
    # slide of any surface (and with the ramp references, a primitive slide is a tap).
    recordings = scripted_recordings(REPETITIONS, 0, cache)
    slides = slide_recordings(REPETITIONS, 0, cache)
    config = SpectrumConfig(channels=(8, 9, 10), log=True, flatten=True)
    references = surface_references(recordings, config, slides)
    ramp = surface_references(recordings, config)
    assert torch.equal(references[:2], ramp[:2]) and not torch.equal(references, ramp)
    assert torch.equal(ramp, surface_references(recordings, config, recordings))
    held_out = record_scripted(surface, 2, seed=11, slide="primitive")
    steady = record_scripted(surface, 2, seed=11)
    slide = MOVEMENTS.index("slide")
    predicted = nearest_class(stream_spectra(held_out, config), references).numpy()
    for movement, expected in (("slide", slide_class(surface)), ("free", 0), ("tap", 1)):
        windows = held_out.label == MOVEMENTS.index(movement)
        assert (predicted[windows] == expected).all(), (movement, predicted[windows])
    on_ramp = nearest_class(stream_spectra(steady, config), references).numpy()
    assert not np.isin(on_ramp[steady.label == slide], range(2, 7)).any()
    with_ramp = nearest_class(stream_spectra(held_out, config), ramp).numpy()
    assert (with_ramp[held_out.label == slide] == 1).all()


def test_the_task_world_pays_for_the_target_slide_only(cache):
    world = SurfaceClassificationWorld(WORLD, seed=3, cache_dir=cache)
    assert world.target == slide_class("coarse_textile") and len(world.channels) == 3
    world.reset(np.array([0]))
    for action in range(8):
        step = world.step(np.array([action]))
        hit = int(nearest_class(step.observation["spectrum"][0], world.class_references)) == \
            world.target
        assert step.reward.tolist() == [float(hit)]
    before = world.finger_world.simulation.true_encoders().copy()
    world.reset(np.array([0]))  # repositions the finger, as at an episode start
    assert not np.allclose(before, world.finger_world.simulation.true_encoders())


def test_a_saved_finger_skill_set_runs_two_classification_episodes(skill_set, cache, tmp_path):
    config = ExploitConfig(task="classify-surface", episodes=2, seed=4, skills=str(skill_set),
                           ex_skill_actions="primitives+explorer+inskills",
                           surface="coarse-textile")
    rows = exploit(config, tmp_path / "run", cache_dir=cache)
    assert [r["episode"] for r in rows] == [1, 2]
    for row in rows:
        assert row["goals"] == row["external_reward"]  # each correct one ends the exSkill
        assert sum(map(int, row["class_counts"].split(";"))) == 20
    checkpoint = load_checkpoint(skill_set)
    agent, world = task_agent(config, checkpoint, cache)
    trained = checkpoint["agent"]
    assert agent.config.share_external_reward and agent.config.k == 5
    assert torch.equal(agent.model.p, AugmentedMarkovModel.saved(trained).p)
    assert torch.equal(agent.abstractor.means, trained["abstractor.means"])
    assert list(world.channels) == checkpoint["world"]["channels"]
    assert (tmp_path / "run" / "metrics.csv").read_text().count("\n") == 3


@pytest.mark.parametrize("actions", ["primitives", "primitives+explorer"])
def test_the_task_from_scratch_runs(actions, cache):
    config = ExploitConfig(task="classify-surface", episodes=2, seed=2, surface="paper",
                           ex_skill_actions=actions, reference_repetitions=REPETITIONS)
    rows = exploit(config, cache_dir=cache)
    assert len(rows) == 2
    called = {m for r in rows for m in r["ex_skill_calls"].split(";") if m}
    assert called <= ({"X"} if actions == "primitives+explorer" else set())
    agent, world = task_agent(config, None, cache)
    assert agent.config.k == 0 and agent.abstractor is None
    assert world.target == slide_class("paper")


def test_mismatched_skill_sets_and_options_are_clear_errors(skill_set, tmp_path):
    with pytest.raises(ValueError, match="needs --surface"):
        task_agent(ExploitConfig(task="classify-surface"))
    with pytest.raises(ValueError, match="--surface is for --task classify-surface"):
        ExploitConfig(surface="paper")
    chain = tmp_path / "chain"
    explore(RunConfig(episodes=1, checkpoint_every=1), chain)
    with pytest.raises(ValueError, match="learned on 'chain-walk'"):
        task_agent(ExploitConfig(task="classify-surface"), load_checkpoint(chain / "last.pt"))
    with pytest.raises(ValueError, match="learned on 'finger-sim'"):
        task_agent(ExploitConfig(), load_checkpoint(skill_set))


def test_cli_exploit_classify_surface_and_a_missing_skill_set(skill_set, cache, tmp_path,
                                                               capsys):
    from tactile_rl.trainers.cli import main

    assert main(["exploit", "--skills", str(skill_set), "--task", "classify-surface",
                 "--surface", "coarse-textile", "--episodes", "2", "--cache", str(cache),
                 "--run-dir", str(tmp_path / "exploit")]) == 0
    assert "2 task episodes" in capsys.readouterr().out
    saved = json.loads((tmp_path / "exploit" / "config.json").read_text())
    assert saved["ex_skill_actions"] == "primitives+explorer+inskills"  # a skill set's default
    assert saved["surface"] == "coarse_textile" and saved["share_external_reward"] is True
    assert main(["reproduce", "fig12", "--quick", "--skills-dir", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert "finger-grating320.pt" in error and "reproduce pretrained" in error


@pytest.mark.slow
def test_cli_fig12_quick(skill_set, cache, tmp_path, tactile_rl_here):
    skills = tmp_path / "skills"
    skills.mkdir()
    shutil.copy(skill_set, skills / "finger-coarse-textile.pt")
    done = tactile_rl_here(
        "reproduce", "fig12", "--quick", "--skills-dir",
        str(skills), "--surfaces", "coarse-textile", "--cache", str(cache),
        "--out", str(tmp_path / "fig"))
    assert done.returncode == 0, done.stderr
    data = json.loads((tmp_path / "fig" / "fig12.json").read_text())
    assert set(data["agents"]) == {"saved skills", "untrained inSkills", "primitives only",
                                   "primitives + explorer"}
    for summary in data["agents"].values():
        assert len(summary["mean"]) == 3 and summary["per_surface"].keys() == {"coarse_textile"}
        assert summary["mean_1_3"] == pytest.approx(sum(summary["mean"]) / 3)
    runs = {r["agent"]: r for r in data["runs"]}
    assert len(data["runs"]) == 4 and len(runs["saved skills"]["inskill_classes_before"]) == 5
    # The baseline has as many inSkills (untrained); the k = 0 agents have none.
    assert len(runs["untrained inSkills"]["inskill_classes_before"]) == 5
    assert runs["primitives only"]["inskill_classes_before"] == []
    assert data["per_surface_claims"] is False  # 1 repeat: no per-surface claims
    assert (tmp_path / "fig" / "fig12.png").stat().st_size > 1000
    # Every finished run was kept as it came; --resume reuses them all and runs none.
    units = tmp_path / "fig" / "fig12.units"
    kept = sorted(path.name for path in units.glob("*-r0.json"))
    assert kept == ["primitives-+-explorer-coarse_textile-r0.json",
                    "primitives-only-coarse_textile-r0.json",
                    "saved-skills-coarse_textile-r0.json",
                    "untrained-inSkills-coarse_textile-r0.json"]
    settings = json.loads((units / "settings.json").read_text())
    assert settings["episodes"] == 3
    # The settings name the skill set by its content, not by where it lies: a copy elsewhere
    # resumes, a changed skill set does not (below).
    header = settings["skills"]["coarse_textile"]
    assert header["sha256"] == hashlib.sha256(skill_set.read_bytes()).hexdigest()
    assert "path" not in header
    moved = tmp_path / "moved"
    shutil.copytree(skills, moved)
    again = tactile_rl_here(
        "reproduce", "fig12", "--quick", "--skills-dir",
        str(moved), "--surfaces", "coarse-textile", "--cache", str(cache),
        "--out", str(tmp_path / "fig"), "--resume")
    assert again.returncode == 0, again.stderr
    assert "fig12: 0 runs in" in again.stdout
    resumed = json.loads((tmp_path / "fig" / "fig12.json").read_text())
    assert resumed["runs_resumed"] == 4 and resumed["agents"] == data["agents"]
    # A regenerated skill set (other bytes under the same name) is other settings.
    regenerated = load_checkpoint(moved / "finger-coarse-textile.pt")
    regenerated["note"] = "made again"
    save_checkpoint(moved / "finger-coarse-textile.pt", regenerated)
    refused = tactile_rl_here(
        "reproduce", "fig12", "--quick", "--skills-dir",
        str(moved), "--surfaces", "coarse-textile", "--cache", str(cache),
        "--out", str(tmp_path / "fig"), "--resume")
    assert refused.returncode != 0
    assert "made with other settings (skills differ)" in refused.stderr
    # --agents runs a subset only: the skilled agent and the paper's baseline, nothing else.
    subset = tactile_rl_here(
        "reproduce", "fig12", "--quick", "--skills-dir",
        str(skills), "--surfaces", "coarse-textile", "--cache", str(cache),
        "--out", str(tmp_path / "subset"), "--agents", "untrained", "saved-skills")
    assert subset.returncode == 0, subset.stderr
    assert "fig12: 2 runs in" in subset.stdout
    only = json.loads((tmp_path / "subset" / "fig12.json").read_text())
    assert list(only["agents"]) == ["saved skills", "untrained inSkills"]
    assert list(only["ratios_saved_skills_over"]) == ["untrained inSkills"]
    # The same seeds and references: each agent's run is the full experiment's run.
    assert only["agents"]["saved skills"]["mean"] == data["agents"]["saved skills"]["mean"]
