"""``tactile-rl explore``'s options, built from light modules only (the configs, the standard
library): ``tactile-rl explore --help`` and its argument errors answer without importing torch.
The command itself is :mod:`tactile_rl.trainers.explore`.
"""

from __future__ import annotations

import argparse

from tactile_rl.agent.config import AgentConfig
from tactile_rl.config import ModelConfig
from tactile_rl.envs.chain_walk_config import ChainWalkConfig
from tactile_rl.envs.finger_world_config import FingerWorldConfig
from tactile_rl.envs.hardware.link import HardwareLink
from tactile_rl.trainers.config_cli import add_config_arguments
from tactile_rl.trainers.env_registry import ENTRIES, ENVS, all_abstractors
from tactile_rl.trainers.options.gym import add_gym_arguments
from tactile_rl.trainers.options.run_folder import (
    add_logger_argument,
    add_run_arguments,
    check_logger,
)

QUICK_EPISODES, QUICK_CALIBRATION_REPETITIONS = 5, 4
"""``--quick``: the episodes, and the finger's calibration repetitions (as
:mod:`tactile_rl.trainers.run_config` applies them)."""


def seed_range(text: str) -> list[int]:
    """``--seeds A-B`` (or one seed ``A``): the seeds A..B."""
    first, dash, last = text.partition("-")
    try:
        a, b = int(first), int(last) if dash else int(first)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A-B (e.g. 0-31), got {text!r}") from None
    if a < 0 or b < a:
        raise argparse.ArgumentTypeError(f"expected A-B with 0 <= A <= B, got {text!r}")
    return list(range(a, b + 1))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env", default="chain-walk", metavar="ENV",
                        help="; ".join(f"{name}: {ENTRIES[name].summary}" for name in ENVS)
                        + "; gym:<ID> or gym:<module>:<ID>: a gymnasium env (discrete "
                          "observations as states, continuous ones through --abstractor), "
                          "e.g. gym:FrozenLake-v1, gym:MountainCar-v0")
    parser.add_argument("--inskills", type=int, default=None,
                        help="k, the number of inSkills (default: 4 chain walk, 5 finger)")
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes to run (default: 200 chain walk, 100 finger; "
                             "with --resume: the run's own)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seeds", type=seed_range, default=None, metavar="A-B",
                        help="run agents of seeds A..B in lockstep on one batched world (each "
                             "learns as a run of its seed alone would); metrics.csv then has "
                             "a row per agent and episode, with its seed")
    parser.add_argument("--checkpoint-every", type=int, default=None,
                        help="default: 50 chain walk, 25 finger")
    parser.add_argument("--abstractor", default=None, choices=all_abstractors(),
                        help="default: equal-division (chain walk, discrete gym envs), kmeans "
                             "(finger, continuous gym envs); grid: continuous gym envs")
    parser.add_argument("--quick", action="store_true",
                        help=f"a tiny budget for tests: {QUICK_EPISODES} episodes (and a "
                             f"{QUICK_CALIBRATION_REPETITIONS}-repetition calibration on the "
                             f"finger) unless given")
    add_run_arguments(parser, "<env>[-<surface>]-k<k>-seed<seed>")
    add_logger_argument(parser)
    add_gym_arguments(parser)
    parser.add_argument("--literal", action="store_true",
                        help="the literal reading of the paper (docs/design.md#validation) "
                             "instead of the pinned choices")
    add_config_arguments(parser, AgentConfig, skip=("k", "ex_skill_goal"),
                         title="agent (Table 1; the finger column with --env finger-sim or "
                               "finger-hw)")
    add_config_arguments(parser, ModelConfig, title="Markov model (Table 1)")
    add_config_arguments(parser, ChainWalkConfig, title="chain walk")
    add_config_arguments(parser, FingerWorldConfig,
                         title="finger (--env finger-sim; with finger-hw all but "
                               f"{', '.join(FingerWorldConfig.SIMULATION_FIELDS)})")
    add_config_arguments(parser, HardwareLink, title="real finger (--env finger-hw)")


def check_arguments(args: argparse.Namespace) -> None:
    """The whole run checked once the line has parsed, before torch loads: its configuration
    (:func:`tactile_rl.trainers.run_config.config_from_args`) and its run folder."""
    from tactile_rl.trainers.locations import RUNS_ROOT
    from tactile_rl.trainers.options.output_folder import check_output_folder
    from tactile_rl.trainers.run_config import config_from_args

    config = config_from_args(args)
    check_logger(args.logger)
    check_output_folder(args.run_dir or RUNS_ROOT / config.default_name(), "--run-dir")
