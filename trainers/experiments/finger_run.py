"""The finger exploration run behind Figures 9 and 10: made once, then reused from its folder.

A finished run made by ``tactile-rl explore --env finger-sim`` can be plotted by passing its
folder as ``--run-dir``: its own saved configuration is used. Without ``--run-dir`` the run
lives in ``./runs/figures-<name>-<episodes>`` and is made on first use.

Each inSkill is named by its nearest scripted movement class: the Euclidean distance of its
cluster centre (a flattened spectrum) to the mean spectrum of the scripted free, tap and slide
windows recorded on the same surface with the same channels and filter
(:func:`tactile_rl.envs.finger_observer.reference_spectra`).
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.envs.finger.scripted import MOVEMENTS
from tactile_rl.envs.finger_observer import nearest_movements
from tactile_rl.envs.finger_world import FingerWorld, FingerWorldConfig
from tactile_rl.trainers.checkpoint import load_checkpoint
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.locations import RUNS_ROOT
from tactile_rl.trainers.options.explore import QUICK_CALIBRATION_REPETITIONS
from tactile_rl.trainers.options.figures import FINGER_RUN_QUICK_EPISODES as QUICK_EPISODES
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.run_factory import build


def run_config(args: argparse.Namespace) -> RunConfig:
    """The run the figure arguments describe (the same as ``explore --env finger-sim``'s)."""
    episodes = QUICK_EPISODES if args.quick else int(args.episodes)
    finger = FingerWorldConfig(surface=args.surface)
    if args.quick:
        finger = dataclasses.replace(finger,
                                     calibration_repetitions=QUICK_CALIBRATION_REPETITIONS)
    return RunConfig(env="finger-sim", episodes=episodes, seed=args.seed, checkpoint_every=25,
                     agent=AgentConfig.finger(k=args.inskills), finger=finger,
                     abstractor="" if args.abstractor == "kmeans" else args.abstractor)


@dataclass
class FingerRun:
    """A finished finger run, loaded: the agent, its world and where it lives."""

    agent: CuriousAgent
    world: FingerWorld
    config: RunConfig
    run_dir: Path


def load_run(run_dir: Path) -> FingerRun | None:
    """The finished finger run in ``run_dir``, or None if it holds none yet."""
    last = run_dir / "last.pt"
    if not last.is_file():
        return None
    checkpoint = load_checkpoint(last)
    config = RunConfig.from_dict(checkpoint["config"])
    if config.env != "finger-sim":
        raise ValueError(f"{run_dir} holds a {config.env} run, not a finger-sim one")
    if int(checkpoint["episode"]) != config.episodes:
        raise ValueError(f"{run_dir} is unfinished (episode {checkpoint['episode']} of "
                         f"{config.episodes}): finish it with explore --resume")
    agent, world = build(config)
    agent.load_state_dict(checkpoint["agent"])
    world.load_state_dict(checkpoint["world"])
    assert isinstance(world, FingerWorld)
    return FingerRun(agent, world, config, run_dir)


def trained_run(args: argparse.Namespace) -> FingerRun:
    """Load the run in ``--run-dir`` (or the default folder) if finished, else make it."""
    config = run_config(args)
    run_dir = args.run_dir or RUNS_ROOT / f"figures-{config.default_name()}-{config.episodes}"
    loaded = load_run(run_dir)
    if loaded is not None:
        return loaded
    explore(config, run_dir, quiet=False)  # a bar: it takes a while
    made = load_run(run_dir)
    assert made is not None
    return made


def inskill_names(run: FingerRun) -> tuple[list[str], Tensor]:
    """Each inSkill's nearest scripted movement class and its ``[k, 3]`` distances."""
    abstractor = run.agent.abstractor
    assert abstractor is not None, "a finger run always has an abstractor (k >= 1)"
    centres = abstractor.centres().to(torch.float64)
    return nearest_movements(centres, run.world.movement_references)


def coverage(names: list[str]) -> dict[str, list[int]]:
    """Which inSkills (1-based) are nearest each movement class."""
    return {m: [j + 1 for j, name in enumerate(names) if name == m] for m in MOVEMENTS}
