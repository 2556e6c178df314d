"""What the engine needs of B environments stepped in lockstep: the batched function form.

A world resets a subset of its members and steps all of them with one primitive each. Each
call returns a :class:`WorldStep`: the RL states, the observations (tensors with a leading
``[B]`` dimension, keyed by name: the abstractor classifies one key and learns from another),
the external rewards and, where a sensor can lose a window, which observations are usable.

The project's own worlds write their dynamics once as such functions and their TorchRL
``EnvBase`` calls the same functions (docs/design.md#torchrl);
:class:`tactile_rl.agent.torchrl_world.TorchRLWorld` makes any discrete-action TorchRL env a
world.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from torch import Tensor


@dataclass
class WorldStep:
    """The outcome of a reset (for the reset members) or a step (for all members).

    Attributes:
        state: ``[rows]`` int64, the RL states s' (indices into the model).
        observation: tensors ``[rows, ...]`` by key (``sensor``, ``spectrum``, ``state``...).
        reward: ``[rows]`` float64, the task's reward (0 in curious mode; 0 after a reset).
        valid: ``[rows]`` bool, whether each observation is usable (a lost sensor window is
            not); None: all are.
        next_start: after a step, ``[B]`` the states the next decisions start from when some
            members' own episodes ended and they were reset (a TorchRL env's ``done``); the
            transition into ``state`` is recorded first. None: they go on from ``state``.
        terminated: after a step, ``[rows]`` bool, whether the env itself ended each member's
            episode in a terminal state (gymnasium's ``terminated``, not a time limit's
            truncation). A task on the env's own reward ends its exSkill there. None: the env
            knows no terminal states (an exSkill's goal is then a positive reward).
    """

    state: np.ndarray
    observation: Mapping[str, Tensor]
    reward: np.ndarray
    valid: np.ndarray | None = None
    next_start: np.ndarray | None = None
    terminated: np.ndarray | None = None


def check_one_member(rows: np.ndarray | list[int], action: np.ndarray | None = None) -> None:
    """Refuse a reset or step of anything but member 0 of a one-member world."""
    if list(np.asarray(rows).reshape(-1)) != [0] or (
            action is not None and np.asarray(action).size != 1):
        raise ValueError("this world has one member (B = 1): reset rows [0], step one action")


class World(Protocol):
    """B environments as the engine steps them.

    A world may also define ``end_episode() -> None``, which
    :meth:`tactile_rl.agent.CuriousAgent.run_episode` calls once per episode, after the
    agent's own end-of-episode updates (model, abstractor, LSPI): a world whose states come
    from a learned state abstraction (a continuous observation,
    :class:`tactile_rl.agent.torchrl_world.TorchRLWorld`) updates it there. Whatever it
    learns belongs in the world's ``state_dict``.
    """

    n_states: int
    n_primitives: int
    batch_size: int

    def reset(self, rows: np.ndarray) -> WorldStep:
        """Start members ``rows`` (an episode start, or a restart after the top module
        ended); the other members are untouched."""

    def step(self, action: np.ndarray) -> WorldStep:
        """Apply one primitive per member (``action`` ``[B]`` int64)."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-exactly (RNG states)."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        ...
