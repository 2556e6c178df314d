"""The options of a gymnasium env (``--env gym:<ID>``), for ``explore`` and ``exploit``: the
env's keyword arguments and how a continuous observation becomes states. Light: the standard
library and :mod:`tactile_rl.envs.gym.config` only (``--help`` imports no torch).
"""

from __future__ import annotations

import argparse

from tactile_rl.envs.gym.config import (
    CONTINUOUS_ABSTRACTORS,
    DEFAULT_ABSTRACT_STATES,
    GymConfig,
    parse_env_option,
)

GYM_OPTIONS = {"--env-option": None, "--abstract-states": None,
               "--observation-key": "observation"}
"""The gym options and their defaults (another env refuses them when given)."""


def add_gym_arguments(parser: argparse.ArgumentParser) -> None:
    """``--env-option KEY=VALUE`` (repeatable), ``--abstract-states N`` and
    ``--observation-key KEY``, in a group of their own."""
    group = parser.add_argument_group(
        "gymnasium env (--env gym:<ID>, or gym:your_module:YourEnv-v0 for an env your module in "
        "the current folder registers)")
    group.add_argument("--env-option", action="append", default=None, metavar="KEY=VALUE",
                       help="a keyword argument of the env's constructor, e.g. map_name=8x8 "
                            "or is_slippery=false (repeatable; true/false, null, numbers, "
                            "else a string)")
    group.add_argument("--abstract-states", type=int, default=None, metavar="N",
                       help=f"for a continuous (Box) observation: the number of states it is "
                            f"divided into ({', '.join(CONTINUOUS_ABSTRACTORS)} clusters or "
                            f"cells; default {DEFAULT_ABSTRACT_STATES}, a grid n**D >= "
                            f"{DEFAULT_ABSTRACT_STATES})")
    group.add_argument("--observation-key", default="observation", metavar="KEY",
                       help="the observation that holds the state (a Dict space's key; "
                            "default: observation)")


def gym_config_from_args(env_id: str, args: argparse.Namespace) -> GymConfig:
    """The :class:`GymConfig` of ``--env gym:<env_id>`` and the options above.

    Raises:
        ValueError: a malformed or repeated ``--env-option``, or a bad ``--abstract-states``
            (one line naming the option).
    """
    options: dict[str, object] = {}
    for text in getattr(args, "env_option", None) or []:
        key, value = parse_env_option(text)
        if key in options:
            raise ValueError(f"--env-option {key} given twice ({key}={options[key]!r} and "
                             f"{text})")
        options[key] = value
    return GymConfig(id=env_id, options=options,
                     abstract_states=getattr(args, "abstract_states", None),
                     observation_key=getattr(args, "observation_key", None) or "observation")
