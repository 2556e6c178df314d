"""The agent and world of a run, built from its configuration: one factory per env entry
(:mod:`tactile_rl.trainers.env_registry` names them), behind one call, :func:`build`.

Every command, figure, sweep and benchmark that makes an exploration run's agent goes through
:func:`build`; the seeds of the agent's decisions and of a learned abstractor's start are
offsets of the run's seed (:data:`tactile_rl.trainers.run.AGENT_SEED_OFFSET`,
:data:`tactile_rl.trainers.run.ABSTRACTOR_SEED_OFFSET`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tactile_rl.abstractors import Abstractor, EqualDivision, make_abstractor
from tactile_rl.agent import CuriousAgent, World
from tactile_rl.trainers.run import ABSTRACTOR_SEED_OFFSET, AGENT_SEED_OFFSET
from tactile_rl.trainers.run_config import RunConfig


@dataclass
class RunParts:
    """What an env's factory makes: the world, the inSkills' abstractor and the observation
    keys the abstractor classifies (``sensor_key``) and learns from (``learn_key``)."""

    world: World
    abstractor: Abstractor | None
    sensor_key: str
    learn_key: str


Factory = Callable[[RunConfig, "Path | None"], RunParts]


def build(config: RunConfig, run_dir: Path | None = None) -> tuple[CuriousAgent, World]:
    """The agent and its world for a run (seeded from ``config.seed``); close a world that
    holds a connection (the real finger) with ``world.close()``.

    Args:
        run_dir: the run folder, for what an env keeps there (the real finger's encoder
            calibration); None: nothing is kept.
    """
    parts = make_parts(config, run_dir)
    seeds: int | list[int] = config.seed + AGENT_SEED_OFFSET
    if config.agents > 1:
        seeds = [seed + AGENT_SEED_OFFSET for seed in config.seeds]
    agent = CuriousAgent(parts.world.n_states, parts.world.n_primitives, config.agent,
                         parts.abstractor, seeds=seeds,
                         sensor_key=parts.sensor_key, learn_key=parts.learn_key)
    return agent, parts.world


def make_parts(config: RunConfig, run_dir: Path | None = None) -> RunParts:
    """The world and the inSkills' abstractor of ``config``'s env (its entry's factory)."""
    module, _, name = config.entry.factory.partition(":")
    factory: Factory = getattr(importlib.import_module(module), name)
    return factory(config, run_dir)


def chain_walk(config: RunConfig, run_dir: Path | None) -> RunParts:
    """The chain walk; the inSkills divide the range of true states seen so far (the
    abstractor learns the ``state`` range and classifies the noisy ``sensor``)."""
    from tactile_rl.envs.chain_walk import ChainWalk

    world = ChainWalk(config.chain_walk, seeds=config.seeds)
    batch = (config.agents,) if config.agents > 1 else ()
    abstractor = EqualDivision(config.agent.k, batch_shape=batch) if config.agent.k else None
    return RunParts(world, abstractor, "sensor", "state")  # k = 0: explorer only


def _finger_abstractor(config: RunConfig, num_features: int) -> Abstractor | None:
    if config.agent.k == 0:  # explorer only: no inSkills, nothing to cluster
        return None
    return make_abstractor(config.abstractor_kind, config.agent.k, num_features=num_features,
                           seed=config.seed + ABSTRACTOR_SEED_OFFSET)


def finger_sim(config: RunConfig, run_dir: Path | None) -> RunParts:
    """The simulated finger: it records its calibration first (channels, references); the
    abstractor clusters its flattened spectra."""
    from tactile_rl.envs.finger_world import FingerWorld

    world = FingerWorld(config.finger, seed=config.seed)
    return RunParts(world, _finger_abstractor(config, world.num_features), "spectrum",
                    "spectrum")


def finger_hw(config: RunConfig, run_dir: Path | None) -> RunParts:
    """The real finger (or its emulator), connected with its encoder calibration
    (:func:`tactile_rl.trainers.hardware_run.encoder_calibration_for`, kept in ``run_dir``)."""
    from tactile_rl.envs.hardware_world import HardwareFingerWorld
    from tactile_rl.trainers.hardware_run import encoder_calibration_for

    calibration = encoder_calibration_for(config.hardware, run_dir)
    world = HardwareFingerWorld.connect(config.hardware, calibration, config.finger,
                                        seed=config.seed)
    return RunParts(world, _finger_abstractor(config, world.num_features), "spectrum",
                    "spectrum")


def gym(config: RunConfig, run_dir: Path | None) -> RunParts:
    """A gymnasium env (:func:`tactile_rl.envs.gym.world.build_gym`: discrete observations as
    they are, continuous ones through a state abstraction)."""
    from tactile_rl.envs.gym.world import build_gym

    assert config.gym is not None  # RunConfig fills it in for a gym env
    parts = build_gym(config.gym, config.abstractor, config.agent.k, config.seeds,
                      ABSTRACTOR_SEED_OFFSET)
    return RunParts(parts.world, parts.abstractor, parts.sensor_key, parts.learn_key)

