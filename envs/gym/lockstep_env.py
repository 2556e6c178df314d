"""B gymnasium envs stepped in lockstep as one TorchRL env (``batch_size=[B]``).

Member b is its own gymnasium env, seeded with its own seed at its first reset and then
drawing from its own generator, so member b of a batch sees what a one-member batch seeded
alike sees (the agents' episodes do not depend on the batch around them). A partial reset
(TorchRL's ``_reset`` mask) resets only the members asked for. ``done`` is gymnasium's
``terminated or truncated``, and ``terminated`` and ``truncated`` are kept apart.

Why not TorchRL's ``GymEnv(id, num_envs=B)``: with torchrl 0.14.1 and gymnasium 1.4 it starts
an ``AsyncVectorEnv`` (one process per member) and then fails its check of the info dict's
spec; one process stepping plain envs is also what small envs want (a FrozenLake step costs
about 10 us, a process round trip far more).

Observations: a ``Discrete`` space is a long state index (``Categorical``; gymnasium's
``start`` subtracted), a ``Box`` a float32 vector (flattened), and a ``Dict`` space of those
gives one entry per key; the single-space key is ``observation``. Actions must be
``Discrete``. The generators and the seeds not yet used are the env's extra state
(``state_dict``), so a run continues bit-exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

SINGLE_KEY = "observation"
"""The observation's key when the space is not a ``Dict``."""


ObservationSpace = gymnasium.spaces.Discrete | gymnasium.spaces.Box


def observation_spaces(space: gymnasium.Space) -> dict[str, ObservationSpace]:
    """The observation entries of ``space`` by key (``Dict``: its keys; else ``observation``).

    Raises:
        ValueError: an entry is neither ``Discrete`` nor ``Box``.
    """
    entries = (dict(space.spaces) if isinstance(space, gymnasium.spaces.Dict)
               else {SINGLE_KEY: space})
    supported: dict[str, ObservationSpace] = {}
    for key, entry in entries.items():
        if not isinstance(entry, (gymnasium.spaces.Discrete, gymnasium.spaces.Box)):
            raise ValueError(f"observation {key!r} is a {type(entry).__name__} space: only "
                             f"Discrete and Box observations are supported")
        supported[str(key)] = entry
    return supported


def _spec(space: ObservationSpace, shape: torch.Size) -> TensorSpec:
    if isinstance(space, gymnasium.spaces.Discrete):
        return Categorical(int(space.n), shape=shape, dtype=torch.long)
    size = math.prod(space.shape)
    low = np.asarray(space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(space.high, dtype=np.float64).reshape(-1)
    if np.isfinite(low).all() and np.isfinite(high).all():
        return Bounded(torch.from_numpy(low).float().expand(*shape, size),
                       torch.from_numpy(high).float().expand(*shape, size),
                       shape=(*shape, size), dtype=torch.float32)
    return Unbounded(shape=(*shape, size), dtype=torch.float32)


class GymnasiumBatch(EnvBase):
    """``len(envs)`` gymnasium envs of one kind as a TorchRL env with ``batch_size=[B]``.

    Args:
        envs: the members (made alike, e.g. by ``gymnasium.make``), B of them.
        seeds: one per member, given to its first reset.
    """

    def __init__(self, envs: Sequence[gymnasium.Env], seeds: Sequence[int]) -> None:
        if len(envs) < 1 or len(envs) != len(seeds):
            raise ValueError(f"one seed per env: {len(envs)} envs, {len(seeds)} seeds")
        B = len(envs)
        super().__init__(batch_size=torch.Size([B]))
        self.members = list(envs)
        first = self.members[0]
        action_space = first.action_space
        if not isinstance(action_space, gymnasium.spaces.Discrete):
            raise ValueError(f"the action space is {action_space}: only Discrete actions are "
                             f"supported (the agent's primitives are a finite set)")
        self.action_start = int(action_space.start)
        self.spaces = observation_spaces(first.observation_space)
        self.discrete = {key: isinstance(space, gymnasium.spaces.Discrete)
                         for key, space in self.spaces.items()}
        shape = self.batch_size
        self.observation_spec = Composite(
            {key: _spec(space, shape) for key, space in self.spaces.items()}, shape=shape)
        self.action_spec = Categorical(int(action_space.n), shape=shape, dtype=torch.long)
        self.reward_spec = Unbounded(shape=(*shape, 1), dtype=torch.float64)
        flag = Categorical(2, shape=(*shape, 1), dtype=torch.bool)
        self.done_spec = Composite(done=flag.clone(), terminated=flag.clone(),
                                   truncated=flag.clone(), shape=shape)
        self.pending_seeds: list[int | None] = [int(s) for s in seeds]
        self.current = {key: (np.zeros(B, dtype=np.int64) if self.discrete[key]
                              else np.zeros((B, math.prod(space.shape or ())), dtype=np.float32))
                        for key, space in self.spaces.items()}
        self._false = torch.zeros(B, 1, dtype=torch.bool)

    # ------------------------------------------------------------------ steps
    def _store(self, b: int, observation: Any) -> None:
        """Member ``b``'s observation into :attr:`current`."""
        values = observation if isinstance(observation, dict) else {SINGLE_KEY: observation}
        for key, array in self.current.items():
            value = values[key]
            if self.discrete[key]:
                array[b] = int(value) - int(self.spaces[key].start)  # type: ignore[union-attr]
            else:
                array[b] = np.asarray(value, dtype=np.float32).reshape(-1)

    def _observations(self) -> dict[str, torch.Tensor]:
        return {key: torch.from_numpy(array.copy()) for key, array in self.current.items()}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        rows = (range(self.batch_size[0]) if mask is None
                else np.flatnonzero(mask.reshape(-1).numpy()))
        for b in rows:
            seed, self.pending_seeds[b] = self.pending_seeds[b], None
            observation, _ = self.members[b].reset(seed=seed)
            self._store(int(b), observation)
        return TensorDict({**self._observations(), "done": self._false.clone(),
                           "terminated": self._false.clone(), "truncated": self._false.clone()},
                          batch_size=self.batch_size)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get("action").reshape(-1).tolist()
        B = len(actions)
        reward = np.empty((B, 1))
        terminated = np.empty((B, 1), dtype=np.bool_)
        truncated = np.empty((B, 1), dtype=np.bool_)
        start = self.action_start
        for b, (env, action) in enumerate(zip(self.members, actions, strict=True)):
            observation, reward[b, 0], terminated[b, 0], truncated[b, 0], _ = env.step(
                action + start)
            self._store(b, observation)
        ended, cut = torch.from_numpy(terminated), torch.from_numpy(truncated)
        return TensorDict({**self._observations(), "reward": torch.from_numpy(reward),
                           "done": ended | cut, "terminated": ended, "truncated": cut},
                          batch_size=self.batch_size)

    def _set_seed(self, seed: int | None) -> None:
        """Member b's next reset is seeded ``seed + b`` (None: unseeded)."""
        self.pending_seeds = [None if seed is None else int(seed) + b
                              for b in range(self.batch_size[0])]

    # ------------------------------------------------------------ state dict
    def get_extra_state(self) -> dict[str, Any]:
        """Each member's generator state and the seeds its first reset has not used yet."""
        return {"np_random": [env.unwrapped.np_random.bit_generator.state
                              for env in self.members],
                "pending_seeds": list(self.pending_seeds)}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        generators = state["np_random"]
        if len(generators) != len(self.members):
            raise ValueError(f"this state holds {len(generators)} members' generators, the "
                             f"env has {len(self.members)} members")
        for env, generator in zip(self.members, generators, strict=True):
            env.unwrapped.np_random.bit_generator.state = generator
        self.pending_seeds = list(state["pending_seeds"])

    def close(self, *, raise_if_closed: bool = True) -> None:
        for env in self.members:
            env.close()
        super().close(raise_if_closed=raise_if_closed)
