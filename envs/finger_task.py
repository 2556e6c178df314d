"""The surface-classification task on the simulated finger (paper section 3.2.3, Figure 12).

Which surface is on the platform? The finger is not told how to find out: its exSkill gets an
external reward of 1 for a primitive whose spectrum (the world's 3-channel dB spectrum, the
one the abstractor clusters) is nearest, among seven reference classes, to the reference
slide spectrum of the surface on the platform, and 0 otherwise. The seven classes are those of
Figure 11: free, tap, and slide on each of the five surfaces.

The references come from the scripted movements (:mod:`envs.finger.scripted`), recorded on
every surface with the world's calibration repetitions and seed, so they are deterministic
(and cacheable on disk): each recording's stream runs through its own streaming filter with the
world's channels, and each class's reference is the mean spectrum of its movement windows.
Free and tap pool all five surfaces (the mean of the five per-surface means, equal counts);
slide has one reference per surface. Nearest means Euclidean distance in dB, as the inSkills
are named by their nearest movement (:func:`envs.finger_world.nearest_movements`).

:class:`SurfaceClassificationWorld` is the task's world: a :class:`~envs.finger_world.FingerWorld`
whose steps carry that reward. When the exSkill ends on a correct classification, the engine
resets the world, which positions the finger at random encoders as at an episode start.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from envs.finger.scripted import Recording, record_scripted
from envs.finger.surfaces import SURFACES
from envs.finger_observer import reference_spectra
from envs.finger_world import FingerWorld, FingerWorldConfig, surface_name
from tactile_rl.agent.world import Observation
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


def surface_references(recordings: dict[str, Recording], config: SpectrumConfig) -> Tensor:
    """``[7, D]`` float64: the reference spectrum of each class in ``CLASSES``.

    Args:
        recordings: a scripted recording of every surface (:func:`scripted_recordings`).
        config: the spectrum the world computes (its channels, dB, flattened).
    """
    missing = [name for name in SURFACES if name not in recordings]
    if missing:
        raise ValueError(f"the references need a recording of every surface; missing "
                         f"{', '.join(missing)}")
    per_surface = torch.stack([reference_spectra(recordings[name], config)
                               for name in SURFACES])  # [surfaces, movements, D]
    free, tap = per_surface[:, 0].mean(0), per_surface[:, 1].mean(0)
    return torch.cat([free[None], tap[None], per_surface[:, 2]])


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
    """

    def __init__(self, config: FingerWorldConfig, seed: int = 0,
                 recordings: dict[str, Recording] | None = None,
                 cache_dir: Path | None = None) -> None:
        if recordings is None:
            recordings = scripted_recordings(config.calibration_repetitions,
                                             config.calibration_seed, cache_dir)
        self.world = FingerWorld(config, seed=seed, calibration=recordings[config.surface])
        self.config = self.world.config
        self.n_states = self.world.n_states
        self.n_primitives = self.world.n_primitives
        self.channels = self.world.channels
        self.num_features = self.world.num_features
        self.references = surface_references(recordings, self.world.spectrum_config)
        self.target = slide_class(config.surface)

    def reset(self) -> Observation:
        """Position the finger at random encoders (an episode start, or after a success)."""
        return self.world.reset()

    def step(self, action: int) -> Observation:
        """Run primitive ``action``; reward 1 if its spectrum is nearest the target slide."""
        observation = self.world.step(action)
        hit = int(nearest_class(observation.sensor, self.references)) == self.target
        observation.external_reward = 1.0 if hit else 0.0
        return observation

    def state_dict(self) -> dict[str, Any]:
        return self.world.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.world.load_state_dict(state)
