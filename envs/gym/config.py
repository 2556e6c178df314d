"""What a run on a gymnasium env is made of (``--env gym:<ID>``): the env's id, its
constructor's keyword arguments and how a continuous observation becomes states.

Standard library only: ``--help`` and argument errors answer without importing torch or
gymnasium. The rules that use it are in :mod:`tactile_rl.envs.gym.world`.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any

DEFAULT_ABSTRACT_STATES = 16
"""N when ``--abstract-states`` is not given: the number of k-means (or autoencoder)
clusters that are a continuous observation's states. A grid takes the smallest number of
cells ``n ** D`` (n per dimension of a D-dimensional observation) that is at least this."""

CONTINUOUS_ABSTRACTORS = ("kmeans", "autoencoder", "grid")
"""``--abstractor`` for a Box observation; the first is the default."""
DISCRETE_ABSTRACTORS = ("equal-division",)
"""``--abstractor`` for a Discrete observation (equal division of the state index)."""

_INTEGER = re.compile(r"[+-]?\d+")
_DECIMAL = re.compile(r"[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?")


def parse_env_option(text: str) -> tuple[str, Any]:
    """``--env-option KEY=VALUE`` as ``(key, value)``.

    The value is read by this rule: ``true`` / ``false`` are booleans, ``null`` is None, a
    decimal integer (``8``, ``-3``) an int, a decimal number (``0.5``, ``1e-3``) a float, a
    value in double quotes the string inside them (``"8"`` is the string 8), and anything else
    the string as typed (``8x8``). The key is a Python identifier (a keyword argument of the
    env's constructor).

    Examples:
        >>> parse_env_option("map_name=8x8")
        ('map_name', '8x8')
        >>> parse_env_option("is_slippery=false")
        ('is_slippery', False)
        >>> parse_env_option("max_episode_steps=50")
        ('max_episode_steps', 50)

    Raises:
        ValueError: the text has no ``=``, or the key is not an identifier.
    """
    key, equals, value = text.partition("=")
    key = key.strip()
    if not equals:
        raise ValueError(f"--env-option {text!r}: expected KEY=VALUE, e.g. map_name=8x8")
    if not key.isidentifier():
        raise ValueError(f"--env-option {text!r}: the key {key!r} is not a keyword argument "
                         f"name (letters, digits and _, not starting with a digit)")
    return key, _value(value)


def _value(text: str) -> Any:
    if text in ("true", "false"):
        return text == "true"
    if text == "null":
        return None
    if _INTEGER.fullmatch(text):
        return int(text)
    if _DECIMAL.fullmatch(text):
        return float(text)
    if len(text) >= 2 and text[0] == text[-1] == '"':
        return text[1:-1]
    return text


@dataclass(frozen=True)
class GymConfig:
    """A gymnasium env and how its observation becomes the agent's states.

    ``dataclasses.asdict(config)`` and ``GymConfig(**values)`` round-trip (also through JSON).
    The config is hashable (by its JSON form); ``options`` is copied, in key order, so a later
    change to the dict passed in does not reach it.

    Attributes:
        id: the gymnasium id (``FrozenLake-v1``), or ``module:ID`` for an env that a module of
            the user's registers when imported (found in the current folder).
        options: keyword arguments to the env's constructor (``gymnasium.make(id, **options)``;
            ``--env-option KEY=VALUE``), JSON values.
        abstract_states: N, the number of states a continuous (Box) observation is divided
            into (clusters or grid cells; ``--abstract-states``); None: the default
            (:data:`DEFAULT_ABSTRACT_STATES`). A discrete observation's states are its own,
            and N must be None there.
        observation_key: which observation holds the state (``--observation-key``): for a
            gymnasium ``Dict`` observation space one of its keys; otherwise ``observation``.
    """

    id: str
    options: dict[str, Any] = field(default_factory=dict)
    abstract_states: int | None = None
    observation_key: str = "observation"

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id.strip(":") or self.id != self.id.strip():
            raise ValueError(f"--env gym:{self.id}: give a gymnasium id, e.g. gym:FrozenLake-v1 "
                             f"or gym:your_module:YourEnv-v0")
        if not isinstance(self.options, dict):
            raise ValueError(f"--env-option: the env's options must be a dict of keyword "
                             f"arguments, got {type(self.options).__name__}")
        for key, value in self.options.items():
            if not isinstance(key, str) or not key.isidentifier():
                raise ValueError(f"--env-option {key!r}: not a keyword argument name")
            try:
                json.dumps(value, allow_nan=False)
            except (TypeError, ValueError):
                raise ValueError(f"--env-option {key}={value!r}: the value must be JSON (a "
                                 f"number, true/false, null, a string, or lists of them)"
                                 ) from None
        object.__setattr__(self, "options", dict(sorted(self.options.items())))
        n = self.abstract_states
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 2):
            raise ValueError(f"--abstract-states must be an integer >= 2 (the number of states "
                             f"a continuous observation is divided into), got {n!r}")
        if not isinstance(self.observation_key, str) or not self.observation_key:
            raise ValueError(f"--observation-key must name an observation, got "
                             f"{self.observation_key!r}")

    def __hash__(self) -> int:
        return hash(json.dumps([self.id, self.options, self.abstract_states,
                                self.observation_key]))

    @property
    def label(self) -> str:
        """How the env is named in messages: ``--env gym:<id>``."""
        return f"--env gym:{self.id}"
