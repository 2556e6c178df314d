"""The surface-classification task on the simulated finger (paper section 3.2.3, Figure 12).

Which surface is on the platform? The finger is not told how to find out: its exSkill gets an
external reward of 1 for a primitive whose spectrum (the world's 3-channel dB spectrum, the
one the abstractor clusters) is nearest, among seven reference classes, to the reference
slide spectrum of the surface on the platform, and 0 otherwise. The seven classes are those of
Figure 11: free, tap, and slide on each of the five surfaces.

The references come from the scripted movements (:mod:`tactile_rl.envs.finger.scripted`), recorded
on
every surface with the world's calibration repetitions and seed, so they are deterministic
(and cacheable on disk): each recording's stream runs through its own streaming filter with the
world's channels, and each class's reference is the mean spectrum of its movement windows.
Free and tap pool all five surfaces (the mean of the five per-surface means, equal counts) of
the calibration recordings; slide has one reference per surface, from a separate recording
of slides performed with the finger's own primitives (:func:`slide_recordings`: from the
scripted slide's pad-contact start pose, one extend or extend+pull primitive). Nearest means
Euclidean distance in dB, as the inSkills are named by their nearest movement
(:func:`tactile_rl.envs.finger_world.nearest_movements`).

Why the slides are the primitives' own (measured with ``python -m
tactile_rl.trainers.experiments.reward_accuracy``, random primitives labelled by what the physics
did,
:mod:`tactile_rl.envs.finger.contact_labels`): the scripted recorder's slide is a steady ~13 mm/s
ramp,
while a primitive's pad slide sticks, then speeds up to ~80 mm/s with contact chatter (its
pad load's > 30 Hz content is ~200x the ramp's), a broadband spectrum nearer the tap. With
the ramp slides as references (200 random episodes of 20 primitives per surface) 6 % of true
pad slides, averaged over the surfaces, were classified as their surface's slide (72-90 % as
tap), and the quiet paper slide took 9-14 % of free and ~43 % of press windows (a 24 % reward
rate on paper by chance; 6 % of no-slide windows rewarded over the surfaces). With the
primitive slides: 40 % of pad slides (22-53 %), 1 % of no-slide windows rewarded, and 76 % of
the rewarded windows are slides of the pad or tip (36 % before). The calibration recordings
(channels, Figs. 6, 7, 11, the skill sets) keep the ramp slide.

:class:`SurfaceClassificationWorld` is the task's world: a
:class:`~tactile_rl.envs.finger_world.FingerWorld`
whose steps carry that reward. When the exSkill ends on a correct classification, the engine
resets the world, which positions the finger at random encoders as at an episode start.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from tactile_rl.agent.world import WorldStep
from tactile_rl.envs.finger.scripted import MOVEMENTS, Recording, SlideKind, record_scripted
from tactile_rl.envs.finger.surface_names import surface_name
from tactile_rl.envs.finger.surfaces import SURFACES
from tactile_rl.envs.finger_observer import reference_spectra, stream_spectra
from tactile_rl.envs.finger_world import FingerWorld, FingerWorldConfig
from tactile_rl.transforms.spectrum import SpectrumConfig

CLASSES: tuple[str, ...] = ("free", "tap",
                            *(f"slide {name.replace('_', '-')}" for name in SURFACES))
"""The seven reference classes, in the order of :func:`surface_references`' rows."""


def slide_class(surface: str) -> int:
    """The index in ``CLASSES`` of the slide over ``surface`` (either spelling)."""
    return 2 + list(SURFACES).index(surface_name(surface))


def scripted_recordings(repetitions: int = 20, seed: int = 0,
                        cache_dir: Path | None = None) -> dict[str, Recording]:
    """The scripted free/tap/slide recordings of every surface (cached in ``cache_dir``)."""
    return {name: record_scripted(name, repetitions, seed=seed, cache_dir=cache_dir)
            for name in SURFACES}


def slide_recordings(repetitions: int = 20, seed: int = 0, cache_dir: Path | None = None,
                     slide: SlideKind = "primitive") -> dict[str, Recording]:
    """Slides alone on every surface, made by ``slide`` (:class:`~tactile_rl.envs.finger.scripted.
    ScriptedRecorder`; default: the finger's own extend primitives), cached in ``cache_dir``."""
    return {name: record_scripted(name, repetitions, seed=seed, cache_dir=cache_dir,
                                  movements=("slide",), slide=slide)
            for name in SURFACES}


def _check_surfaces(recordings: dict[str, Recording], what: str) -> None:
    missing = [name for name in SURFACES if name not in recordings]
    if missing:
        raise ValueError(f"the references need {what} of every surface; missing "
                         f"{', '.join(missing)}")


def surface_references(recordings: dict[str, Recording], config: SpectrumConfig,
                       slides: dict[str, Recording] | None = None) -> Tensor:
    """``[7, D]`` float64: the reference spectrum of each class in ``CLASSES``.

    Args:
        recordings: a scripted recording of every surface (:func:`scripted_recordings`).
        config: the spectrum the world computes (its channels, dB, flattened).
        slides: recordings whose slide windows give the slide references instead
            (:func:`slide_recordings`); None: the slides of ``recordings``.
    """
    _check_surfaces(recordings, "a recording")
    per_surface = torch.stack([reference_spectra(recordings[name], config)
                               for name in SURFACES])  # [surfaces, movements, D]
    free, tap = per_surface[:, 0].mean(0), per_surface[:, 1].mean(0)
    slide = per_surface[:, 2]
    if slides is not None:
        _check_surfaces(slides, "a slide recording")
        label = MOVEMENTS.index("slide")
        slide = torch.stack([stream_spectra(slides[name], config)[
            torch.from_numpy(slides[name].label == label)].mean(0) for name in SURFACES])
    return torch.cat([free[None], tap[None], slide])


def nearest_class(spectra: Tensor, references: Tensor) -> Tensor:
    """``spectra`` ``[..., D]`` -> ``[...]`` long, the index of the nearest reference."""
    rows = spectra.reshape(-1, references.shape[-1]).to(torch.float64)
    return torch.cdist(rows, references.to(torch.float64)).argmin(-1).reshape(spectra.shape[:-1])


class SurfaceClassificationWorld:
    """The simulated finger with the classification reward (``tactile_rl.agent.World``).

    Args:
        config: the finger world (its ``surface`` is the one on the platform).
        seed: seed of the simulation.
        recordings: the scripted recordings of every surface (default: recorded, or loaded
            from ``cache_dir``, with the config's calibration repetitions and seed); the one
            of the platform's surface also calibrates the world's channels.
        cache_dir: folder of cached recordings (None: record in memory).
        slides: the recordings whose slides give the slide references (default:
            :func:`slide_recordings` with the config's calibration repetitions and seed; pass
            ``recordings`` itself for the ramp slides of the scripted recordings).
    """

    def __init__(self, config: FingerWorldConfig, seed: int = 0,
                 recordings: dict[str, Recording] | None = None,
                 cache_dir: Path | None = None,
                 slides: dict[str, Recording] | None = None) -> None:
        if recordings is None:
            recordings = scripted_recordings(config.calibration_repetitions,
                                             config.calibration_seed, cache_dir)
        self.finger_world = FingerWorld(config, seed=seed,
                                        calibration_recording=recordings[config.surface])
        self.config = self.finger_world.config
        self.n_states = self.finger_world.n_states
        self.n_primitives = self.finger_world.n_primitives
        self.channels = self.finger_world.channels
        self.num_features = self.finger_world.num_features
        if slides is None:
            slides = slide_recordings(config.calibration_repetitions, config.calibration_seed,
                                      cache_dir)
        self.class_references = surface_references(  # [7, D], CLASSES order
            recordings, self.finger_world.spectrum_config, slides)
        self.target = slide_class(config.surface)

    batch_size = 1  # one finger: the engine's B = 1

    def reset(self, rows: np.ndarray) -> WorldStep:
        """Position the finger at random encoders (an episode start, or after a success)."""
        return self.finger_world.reset(rows)

    def step(self, action: np.ndarray) -> WorldStep:
        """Run primitive ``action[0]``; reward 1 if its spectrum is nearest the target slide."""
        step = self.finger_world.step(action)
        hit = int(nearest_class(step.observation["spectrum"][0], self.class_references)) \
            == self.target
        step.reward = np.array([1.0 if hit else 0.0])
        return step

    def state_dict(self) -> dict[str, Any]:
        return self.finger_world.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.finger_world.load_state_dict(state)
