"""A gymnasium env's config and options: ``--env-option`` values by their stated rule, the
config's checks and its round trip, and the options as the command line parses them."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from tactile_rl.envs.gym.config import GymConfig, parse_env_option
from tactile_rl.trainers.cli_parser import CommandParser
from tactile_rl.trainers.options.gym import add_gym_arguments, gym_config_from_args


@pytest.mark.parametrize(("text", "expected"), [
    ("map_name=8x8", ("map_name", "8x8")),
    ("is_slippery=false", ("is_slippery", False)),
    ("is_slippery=true", ("is_slippery", True)),
    ("goal=null", ("goal", None)),
    ("max_episode_steps=50", ("max_episode_steps", 50)),
    ("offset=-3", ("offset", -3)),
    ("reward_scale=0.5", ("reward_scale", 0.5)),
    ("tolerance=1e-3", ("tolerance", 0.001)),
    ('label="8"', ("label", "8")),
    ("name=", ("name", "")),
    ("expr=a=b", ("expr", "a=b")),  # the first = splits
    ("word=True", ("word", "True")),  # only lower-case true/false are booleans
])
def test_env_option_values_follow_the_stated_rule(text, expected):
    assert parse_env_option(text) == expected


@pytest.mark.parametrize(("text", "message"), [
    ("map_name", "expected KEY=VALUE"),
    ("8x8=map", "is not a keyword argument name"),
    ("=3", "is not a keyword argument name"),
])
def test_malformed_env_options_are_refused_by_name(text, message):
    with pytest.raises(ValueError, match=f"--env-option .*{message}"):
        parse_env_option(text)


def test_config_round_trips_through_asdict_and_json():
    config = GymConfig("FrozenLake-v1", {"map_name": "8x8", "is_slippery": False},
                       abstract_states=None)
    values = dataclasses.asdict(config)
    assert GymConfig(**values) == config
    assert GymConfig(**json.loads(json.dumps(values))) == config
    assert hash(GymConfig(**values)) == hash(config)
    assert len({config, GymConfig(**values)}) == 1


def test_config_copies_its_options():
    options = {"map_name": "8x8"}
    config = GymConfig("FrozenLake-v1", options)
    options["map_name"] = "4x4"
    assert config.options == {"map_name": "8x8"}


@pytest.mark.parametrize(("values", "message"), [
    ({"id": ""}, "--env gym:"),
    ({"id": "MountainCar-v0", "abstract_states": 1}, "--abstract-states must be an integer >= 2"),
    ({"id": "MountainCar-v0", "abstract_states": True}, "--abstract-states"),
    ({"id": "MountainCar-v0", "abstract_states": 4.0}, "--abstract-states"),
    ({"id": "MountainCar-v0", "options": {"f": object()}}, "--env-option f=.*must be JSON"),
    ({"id": "MountainCar-v0", "options": {"x": float("nan")}}, "--env-option x=nan"),
    ({"id": "MountainCar-v0", "observation_key": ""}, "--observation-key"),
])
def test_bad_configs_name_the_option(values, message):
    with pytest.raises(ValueError, match=message):
        GymConfig(**values)


def test_options_from_the_command_line():
    parser = CommandParser(prog="tactile-rl explore")
    add_gym_arguments(parser)
    args = parser.parse_args(["--env-option", "map_name=8x8", "--env-option",
                              "is_slippery=false", "--abstract-states", "25",
                              "--observation-key", "pos"])
    assert gym_config_from_args("FrozenLake-v1", args) == GymConfig(
        "FrozenLake-v1", {"map_name": "8x8", "is_slippery": False}, 25, "pos")
    assert gym_config_from_args("CartPole-v1", parser.parse_args([])) == GymConfig("CartPole-v1")
    twice = parser.parse_args(["--env-option", "a=1", "--env-option", "a=2"])
    with pytest.raises(ValueError, match="--env-option a given twice"):
        gym_config_from_args("X-v0", twice)


def test_the_options_module_imports_no_torch():
    code = ("import sys; import tactile_rl.trainers.options.gym; "
            "assert 'torch' not in sys.modules and 'gymnasium' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
