"""Placeholder (replaced by the gym adapter's own module)."""

from __future__ import annotations

import argparse

from tactile_rl.envs.gym.config import GymConfig

GYM_OPTIONS = ("--env-option", "--abstract-states", "--observation-key")


def add_gym_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env-option", action="append", default=None)
    parser.add_argument("--abstract-states", type=int, default=None)
    parser.add_argument("--observation-key", default=None)


def gym_config_from_args(env_id: str, args: argparse.Namespace) -> GymConfig:
    return GymConfig(id=env_id)
