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
from tactile_rl.trainers.options.run_folder import add_run_arguments

ENVS = ("chain-walk", "finger-sim", "finger-hw")
FINGER_ENVS = ("finger-sim", "finger-hw")
GYM_PREFIX = "gym:"
"""``--env gym:<ID>``: any gymnasium env with discrete observations and actions, through
TorchRL's ``GymEnv`` (the optional extra ``pip install tactile-rl[gym]``)."""
ENV_ABSTRACTORS: dict[str, tuple[str, ...]] = {
    "chain-walk": ("equal-division",), "finger-sim": ("kmeans", "autoencoder"),
    "finger-hw": ("kmeans", "autoencoder"), "gym": ("equal-division",)}
"""The abstractors each env can use; the first is its default."""
QUICK_EPISODES = 5
QUICK_CALIBRATION_REPETITIONS = 4


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env", default="chain-walk", metavar="ENV",
                        help=f"{', '.join(ENVS)}, or gym:<ID> for a gymnasium env with "
                             f"discrete observations and actions (pip install "
                             f"tactile-rl[gym]), e.g. gym:FrozenLake-v1")
    parser.add_argument("--inskills", type=int, default=None,
                        help="k, the number of inSkills (default: 4 chain walk, 5 finger)")
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes to run (default: 200 chain walk, 100 finger; "
                             "with --resume: the run's own)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--checkpoint-every", type=int, default=None,
                        help="default: 50 chain walk, 25 finger")
    parser.add_argument("--abstractor", default=None,
                        choices=sorted({a for kinds in ENV_ABSTRACTORS.values() for a in kinds}),
                        help="default: equal-division (chain walk), kmeans (finger)")
    parser.add_argument("--quick", action="store_true",
                        help=f"a tiny budget for tests: {QUICK_EPISODES} episodes (and a "
                             f"{QUICK_CALIBRATION_REPETITIONS}-repetition calibration on the "
                             f"finger) unless given")
    add_run_arguments(parser, "<env>[-<surface>]-k<k>-seed<seed>")
    parser.add_argument("--literal", action="store_true",
                        help="the literal reading of the paper (docs/design.md#validation) "
                             "instead of the pinned choices")
    add_config_arguments(parser, AgentConfig, skip=("k",),
                         title="agent (Table 1; the finger column with --env finger-sim or "
                               "finger-hw)")
    add_config_arguments(parser, ModelConfig, title="Markov model (Table 1)")
    add_config_arguments(parser, ChainWalkConfig, title="chain walk")
    add_config_arguments(parser, FingerWorldConfig,
                         title="finger (--env finger-sim; with finger-hw all but "
                               f"{', '.join(FingerWorldConfig.SIMULATION_FIELDS)})")
    add_config_arguments(parser, HardwareLink, title="real finger (--env finger-hw)")
