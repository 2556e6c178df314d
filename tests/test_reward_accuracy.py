"""Ground-truth movement labels and the classification reward's accuracy on them."""

from __future__ import annotations

import numpy as np
import pytest

from tactile_rl.envs.finger.contact_labels import LABELS, label_trace
from tactile_rl.envs.finger.scripted import MOVEMENTS, ScriptedRecorder, record_scripted
from tactile_rl.envs.finger.simulation import PRIMITIVE_NAMES, FingerConfig
from tactile_rl.envs.finger_task import CLASSES, scripted_recordings, slide_recordings
from tactile_rl.envs.finger_world import FingerWorldConfig
from tactile_rl.trainers.experiments.reward_accuracy import NO_SLIDE, confusion, summarise


@pytest.mark.parametrize("slide", ["ramp", "primitive"])
def test_scripted_movements_get_their_own_labels(slide):
    recorder = ScriptedRecorder(FingerConfig(surface="fine_textile"), seed=5, slide=slide)
    expected = {"free": "free", "tap": "tap", "slide": "pad slide"}
    for _ in range(3):
        for kind in MOVEMENTS:
            recorder.perform(kind)
            assert recorder.simulation.last_trace is not None
            assert label_trace(recorder.simulation.last_trace,
                               recorder.simulation.physics.dt_s) == \
                expected[kind], (slide, kind)


def test_a_press_without_moving_is_a_press():
    recorder = ScriptedRecorder(FingerConfig(surface="paper"), seed=2)
    sim = recorder.simulation
    sim.position(0.72, 0.2)  # the slide's start: the pad on the surface
    sim.step(PRIMITIVE_NAMES.index("pull"))  # pull the tendon, MCP held
    sim.step(PRIMITIVE_NAMES.index("pull"))
    assert sim.last_trace is not None
    assert label_trace(sim.last_trace, sim.physics.dt_s) in ("press", "partial slide")
    sim.position(0.2, 0.1)  # lifted
    sim.step(PRIMITIVE_NAMES.index("flex+release"))
    assert sim.last_trace is not None
    assert label_trace(sim.last_trace, sim.physics.dt_s) == "free"


def test_a_primitive_slide_is_one_of_the_slide_primitives_from_a_pad_contact():
    recording = ScriptedRecorder(FingerConfig(surface="paper"), seed=1,
                                 slide="primitive").record(3, ("slide",))
    assert (recording.label >= 0).sum() == 3
    assert np.all(recording.label[recording.label >= 0] == MOVEMENTS.index("slide"))
    assert recording.mems.shape[1:] == (16, 125)
    assert np.all(recording.summary["contact_fraction"] > 0.9)
    assert np.all(recording.summary["pad_distance_mm"] > 3.0)
    with pytest.raises(ValueError, match="slide must be"):
        ScriptedRecorder(slide="sideways")  # type: ignore[arg-type]


def test_the_default_recording_keeps_its_cache_key(tmp_path):
    # The calibration recordings (and so the released skill sets) must not change: explicit
    # defaults load the file the default call wrote; a primitive-slide recording is another.
    first = record_scripted("grating320", 1, seed=0, cache_dir=tmp_path)
    again = record_scripted("grating320", 1, seed=0, cache_dir=tmp_path,
                            movements=MOVEMENTS, slide="ramp")
    assert len(list(tmp_path.iterdir())) == 1
    assert np.array_equal(first.mems, again.mems)
    slides = record_scripted("grating320", 1, seed=0, cache_dir=tmp_path,
                             movements=("slide",), slide="primitive")
    assert len(list(tmp_path.iterdir())) == 2 and len(slides.label) == 6


def test_summarise_counts_hits_false_rewards_and_precision():
    counts = np.zeros((len(LABELS), len(CLASSES)), dtype=np.int64)
    target = 4
    counts[LABELS.index("pad slide"), target] = 3
    counts[LABELS.index("pad slide"), 1] = 1
    counts[LABELS.index("partial slide"), target] = 1
    counts[LABELS.index("free"), 0] = 9
    counts[LABELS.index("press"), target] = 1
    s = summarise(counts, target)
    assert s["pad_slides"] == 4 and s["pad_slide_hit"] == pytest.approx(0.75)
    assert s["false_reward"] == pytest.approx(1 / 10)  # 1 press of 9 free + 1 press
    assert s["precision"] == pytest.approx(3 / 5)
    assert s["precision_any_slide"] == pytest.approx(4 / 5)
    assert s["reward_rate"] == pytest.approx(5 / 15)
    assert set(NO_SLIDE) < set(LABELS)


@pytest.mark.slow
def test_confusion_of_random_primitives_is_seeded(tmp_path):
    world = FingerWorldConfig(calibration_repetitions=2)
    recordings = scripted_recordings(2, 0, tmp_path)
    slides = slide_recordings(2, 0, tmp_path)
    a = confusion("coarse_textile", 2, 6, 3, world, recordings, slides)
    b = confusion("coarse_textile", 2, 6, 3, world, recordings, slides)
    assert a.shape == (len(LABELS), len(CLASSES)) and a.sum() == 12
    assert np.array_equal(a, b)
