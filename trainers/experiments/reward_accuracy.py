"""How well the surface-classification reward (:mod:`tactile_rl.envs.finger_task`) recognises
slides.

The reward of the Fig. 12 task is 1 for a primitive whose spectrum is nearest, among the
seven references (free, tap, slide on each surface), to the slide of the surface on the
platform. This measures that rule against ground truth that does not come from the sensor:
the finger runs uniformly random primitives (``--episodes`` episodes of ``--steps`` steps on
every surface, seeded), each primitive window is labelled by what the physics did
(:func:`tactile_rl.envs.finger.contact_labels.label_trace`: free, tap, onset, lift-off, pad slide,
partial slide, tip slide, press), and the table counts, per surface and true label, the class
the nearest-reference rule assigns.

The summary, per surface: ``pad_slide_hit`` (fraction of true pad slides classified as that
surface's slide: the reward's recall), ``false_reward`` (fraction of the no-slide windows,
free, tap, onset, lift-off and press, classified as that surface's slide), ``precision``
(fraction of rewarded windows that are pad slides; ``precision_any_slide`` counts partial and
tip slides too) and ``reward_rate`` (fraction of all windows rewarded).

``--slide`` picks the slide references: ``primitive`` (the task's: slides made by the
finger's own extend primitives, :func:`tactile_rl.envs.finger_task.slide_recordings`) or ``ramp``
(the
scripted recorder's steady slide, the task's references before). Run with
``python -m tactile_rl.trainers.experiments.reward_accuracy``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tactile_rl.envs.finger.contact_labels import LABELS, label_trace
from tactile_rl.envs.finger.surfaces import SURFACES
from tactile_rl.envs.finger_task import (
    CLASSES,
    SurfaceClassificationWorld,
    nearest_class,
    scripted_recordings,
    slide_recordings,
)
from tactile_rl.envs.finger_world import FingerWorldConfig
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.options.exploit import RECORDINGS_CACHE

NO_SLIDE: tuple[str, ...] = ("free", "tap", "onset", "lift-off", "press")
"""True labels for which a reward is false."""


def confusion(surface: str, episodes: int, steps: int, seed: int,
              world_config: FingerWorldConfig, recordings: dict[str, Any],
              slides: dict[str, Any] | None) -> np.ndarray:
    """``[labels, classes]`` counts of random primitive windows on ``surface``."""
    config = FingerWorldConfig(**{**world_config.__dict__, "surface": surface})
    world = SurfaceClassificationWorld(config, seed=seed, recordings=recordings, slides=slides)
    rng = np.random.default_rng([seed, 1])
    sim = world.finger_world.simulation
    counts = np.zeros((len(LABELS), len(CLASSES)), dtype=np.int64)
    for _ in range(episodes):
        world.reset(np.array([0]))
        for _ in range(steps):
            step = world.finger_world.step(np.array([int(rng.integers(world.n_primitives))]))
            assert sim.last_trace is not None
            truth = LABELS.index(label_trace(sim.last_trace, sim.physics.dt_s))
            spectrum = step.observation["spectrum"][0]
            counts[truth, int(nearest_class(spectrum, world.class_references))] += 1
    return counts


def summarise(counts: np.ndarray, target: int) -> dict[str, float | None]:
    """The reward's recall, false-reward rate and precision from one surface's counts."""
    def fraction(num: float, den: float) -> float | None:
        return float(num / den) if den else None

    pad, rewarded = counts[LABELS.index("pad slide")], counts[:, target]
    no_slide = counts[[LABELS.index(label) for label in NO_SLIDE]]
    slides = [LABELS.index(label) for label in ("pad slide", "partial slide", "tip slide")]
    return {"pad_slides": int(pad.sum()),
            "pad_slide_hit": fraction(pad[target], pad.sum()),
            "false_reward": fraction(no_slide[:, target].sum(), no_slide.sum()),
            "precision": fraction(pad[target], rewarded.sum()),
            "precision_any_slide": fraction(counts[slides, target].sum(), rewarded.sum()),
            "reward_rate": fraction(rewarded.sum(), counts.sum())}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=int, default=40, help="episodes per surface")
    parser.add_argument("--steps", type=int, default=20, help="random primitives per episode")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--slide", choices=("primitive", "ramp"), default="primitive",
                        help="slide references: the finger's own extend primitives (the "
                             "task's) or the scripted recorder's steady ramp")
    parser.add_argument("--repetitions", type=int, default=20,
                        help="scripted repetitions behind the references (the task's: 20)")
    parser.add_argument("--cache", type=Path, default=RECORDINGS_CACHE,
                        help="folder of cached scripted recordings")
    parser.add_argument("--out", type=Path, default=None, help="JSON of the counts")


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)
    if args.episodes < 1 or args.steps < 1:
        raise ValueError(f"--episodes and --steps must be >= 1, got {args.episodes}, "
                         f"{args.steps}")
    world_config = FingerWorldConfig(calibration_repetitions=args.repetitions)
    recordings = scripted_recordings(args.repetitions, 0, args.cache)
    slides = (slide_recordings(args.repetitions, 0, args.cache)
              if args.slide == "primitive" else recordings)
    surfaces: dict[str, Any] = {}
    short = [c.replace("slide ", "s:")[:9] for c in CLASSES]
    for i, surface in enumerate(SURFACES):
        counts = confusion(surface, args.episodes, args.steps, args.seed + i, world_config,
                           recordings, slides)
        target = 2 + i
        surfaces[surface] = {"counts": counts.tolist(), **summarise(counts, target)}
        print(f"== {surface} (rewarded: {CLASSES[target]})")
        print(f"{'true label':14s} {'n':>5s} " + " ".join(f"{c:>9s}" for c in short))
        for j, label in enumerate(LABELS):
            n = counts[j].sum()
            if n:
                print(f"{label:14s} {n:5d} " + " ".join(f"{v / n:9.2f}" for v in counts[j]))
        s = surfaces[surface]
        print("  " + "  ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}"
                               for k, v in s.items() if k != "counts"))
    keys = ("pad_slide_hit", "false_reward", "precision", "precision_any_slide", "reward_rate")
    mean = {k: float(np.mean([s[k] for s in surfaces.values() if s[k] is not None]))
            for k in keys}
    print("mean over surfaces: " + "  ".join(f"{k} {v:.2f}" for k, v in mean.items()))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(
            {"slide": args.slide, "episodes": args.episodes, "steps": args.steps,
             "seed": args.seed, "repetitions": args.repetitions, "labels": list(LABELS),
             "classes": list(CLASSES), "surfaces": surfaces, "mean": mean}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
