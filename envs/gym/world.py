"""Placeholder (replaced by the gym adapter's own module): discrete gymnasium envs only."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from tactile_rl.envs.gym.config import GymConfig


@dataclass
class GymParts:
    world: Any
    abstractor: Any
    sensor_key: str
    learn_key: str


def build_gym(config: GymConfig, abstractor: str, k: int, seeds: Sequence[int],
              abstractor_seed: int) -> GymParts:
    from torchrl.envs import GymEnv

    from tactile_rl.abstractors import EqualDivision
    from tactile_rl.agent.torchrl_world import TorchRLWorld

    env = GymEnv(config.id, **config.options)
    env.set_seed(seeds[0])
    return GymParts(TorchRLWorld(env), EqualDivision(k) if k else None, "state", "state")
