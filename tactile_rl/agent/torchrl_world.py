"""Any discrete-action TorchRL environment as the engine's world (docs/design.md#torchrl).

:class:`TorchRLWorld` wraps an ``EnvBase`` with ``batch_size=[B]`` (or ``[]`` for one member)
whose action spec is discrete (``Categorical`` or ``OneHot``) and which has a discrete state
observation (a ``Categorical`` index or a ``OneHot`` vector, e.g. gymnasium's ``Discrete``
spaces through TorchRL's ``GymEnv``). It costs one ``env.step`` per lockstep step, whatever B.

Observations handed to the agent: ``state`` (the state index, long ``[B]``) and every other
observation key of the env, as it comes. An env episode that ends (``done``) inside the
agent's episode is reset by TorchRL's ``step_and_maybe_reset``: the transition into the final
state is recorded, and the agent goes on from the reset state. With ``valid_key``, that
observation ([B] or [B, 1] bool) says which members' observations are usable (a lost sensor
window is not: :attr:`WorldStep.valid`).

A continuous state observation (a Box, e.g. MountainCar's position and velocity) is made
discrete by a *state abstraction*: an abstractor with batch shape ``[B]`` (one per member,
:class:`tactile_rl.abstractors.PerAgentAbstractor`) whose clusters are the RL states. The world
keeps every step's observation of the episode and, at :meth:`TorchRLWorld.end_episode` (which
the agent calls after its own end-of-episode updates), the abstraction learns from them; it
is part of the world's ``state_dict``. The observations then hold the raw observation under
its own key besides ``state``. Where the env has a ``terminated`` entry,
:attr:`WorldStep.terminated` carries it (not a time limit's truncation).

``state_dict`` holds the env's own ``state_dict`` (a ``TransformedEnv``'s includes its
transforms' buffers and its base env's extra state), for a gymnasium env its generator, and
the state abstraction's state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.data import Categorical, OneHot
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.utils import step_mdp

from tactile_rl.abstractors import Abstractor
from tactile_rl.agent.world import WorldStep


def _discrete_size(spec: Any, what: str) -> int:
    if not isinstance(spec, (Categorical, OneHot)):
        raise ValueError(f"the env's {what} spec must be discrete (Categorical or OneHot), got "
                         f"{type(spec).__name__}: the curious agent needs a finite set")
    return int(spec.space.n)


def env_state(env: EnvBase) -> dict[str, Any]:
    """``env``'s state: a ``TransformedEnv``'s transform buffers and, recursively, its base
    env's (``TransformedEnv.state_dict`` holds the transform's alone)."""
    if isinstance(env, TransformedEnv):
        return {"transform": dict(env.transform.state_dict()),
                "base_env": env_state(env.base_env)}
    return {"env": dict(env.state_dict())}


def load_env_state(env: EnvBase, state: dict[str, Any]) -> None:
    """Restore :func:`env_state`."""
    if isinstance(env, TransformedEnv):
        env.transform.load_state_dict(state["transform"])
        load_env_state(env.base_env, state["base_env"])
    else:
        env.load_state_dict(state["env"])


class TorchRLWorld:
    """B members of a TorchRL env stepped together.

    Args:
        env: the env (``batch_size`` ``[B]`` or ``[]``).
        state_key: the observation that holds the discrete state.
        valid_key: the observation that says whether each member's observation is usable;
            None: all are.
        observation_keys: the observations handed to the agent besides ``state``; None: every
            other observation of the env.
        step_keys: the entries of the current observation a step reads besides the action
            (an env whose state lives in the env, such as the finger's, reads none: ``()``);
            None: all of them (an env may read its observation back). TorchRL's
            ``TransformedEnv`` copies what a step is given, a sensor window included.
        state_abstraction: for a continuous ``state_key`` observation, the abstractor (batch
            shape ``[B]``) whose clusters are the states; None: the observation is discrete.
    """

    def __init__(self, env: EnvBase, state_key: str = "observation",
                 valid_key: str | None = None,
                 observation_keys: tuple[str, ...] | None = None,
                 step_keys: tuple[str, ...] | None = None,
                 state_abstraction: Abstractor | None = None) -> None:
        if env.batch_size.numel() != len(env.batch_size) and len(env.batch_size) > 1:
            raise ValueError(f"the env's batch_size must be [B] or [], got {list(env.batch_size)}")
        self.env = env
        self.batch_size = int(env.batch_size.numel())
        self.unbatched = len(env.batch_size) == 0
        self.env_batch_size = env.batch_size  # (a TransformedEnv's property costs per call)
        self.action_key = env.action_key
        observation_spec = env.observation_spec
        if state_key not in observation_spec:
            raise ValueError(f"the env has no observation {state_key!r}; its observations: "
                             f"{', '.join(map(str, observation_spec.keys()))}")
        self.state_key = state_key
        self.state_spec = observation_spec[state_key]
        self.state_abstraction = state_abstraction
        if state_abstraction is None:
            self.n_states = _discrete_size(self.state_spec, f"{state_key!r} observation")
        elif tuple(getattr(state_abstraction, "batch_shape", ())) != (self.batch_size,):
            raise ValueError(f"the state abstraction needs batch shape [{self.batch_size}] (one "
                             f"per member, e.g. a PerAgentAbstractor), got "
                             f"{list(getattr(state_abstraction, 'batch_shape', ()))}")
        else:
            self.n_states = state_abstraction.num_clusters
        self.action_spec = env.full_action_spec[env.action_key]
        self.n_primitives = _discrete_size(self.action_spec, "action")
        self.one_hot_actions = isinstance(self.action_spec, OneHot)
        # A one-hot action is a row of this table: NumPy indexes it in a microsecond, where
        # torch's one_hot and cast cost tens at every step.
        self._one_hot_rows = (np.eye(self.n_primitives, dtype=torch.empty(
            (), dtype=self.action_spec.dtype).numpy().dtype) if self.one_hot_actions else None)
        if valid_key is not None and valid_key not in observation_spec:
            raise ValueError(f"the env has no observation {valid_key!r} (valid_key); its "
                             f"observations: {', '.join(map(str, observation_spec.keys()))}")
        self.valid_key = valid_key
        if observation_keys is None:  # a continuous state observation is handed on as well
            self.observation_keys = [key for key in observation_spec
                                     if key != state_key or state_abstraction is not None]
        else:
            missing = [key for key in observation_keys if key not in observation_spec]
            if missing:
                raise ValueError(f"the env has no observation {missing[0]!r}; its observations: "
                                 f"{', '.join(map(str, observation_spec.keys()))}")
            self.observation_keys = list(observation_keys)
        self.step_keys = None if step_keys is None else list(step_keys)
        self.reward_key = env.reward_key
        self.terminated_key = "terminated" if "terminated" in env.full_done_spec else None
        self._root: TensorDictBase | None = None
        self.steps = 0  # steps taken, for messages
        self._episode: list[Tensor] = []  # the state observations the abstraction learns from

    # --------------------------------------------------------------- helpers
    def _rows(self, value: Tensor) -> Tensor:
        """``value`` with the env's batch dims as one ``[B]`` dim."""
        return value.reshape(self.batch_size, *value.shape[len(self.env_batch_size):])

    def _states(self, value: Tensor) -> np.ndarray:
        if self.state_abstraction is not None:
            return self.state_abstraction(self._rows(value)).numpy().astype(np.int64)
        # NumPy reshapes, casts and finds a one-hot's index for a few hundred ns, where a
        # torch op costs microseconds
        values = value.numpy()
        if isinstance(self.state_spec, OneHot):
            values = values.argmax(axis=-1)
        return values.reshape(self.batch_size).astype(np.int64)

    def _check_finite(self, key: str, value: Tensor, valid: np.ndarray | None) -> None:
        """Refuse an observation that is not finite (a NaN from the env would silently
        poison the abstractor and the model), in the members whose observation is usable."""
        if not value.is_floating_point():
            return
        values = value.detach().numpy().reshape(self.batch_size, -1)
        finite = np.isfinite(values).all(axis=1)
        bad = ~finite if valid is None else ~finite & valid
        if bad.any():
            raise ValueError(f"the env's observation {key!r} is not finite (NaN or inf) after "
                             f"its step {self.steps} in member(s) "
                             f"{', '.join(map(str, np.flatnonzero(bad)))}: the run stops here "
                             f"(its last checkpoint is kept)")

    def _outcome(self, td: TensorDictBase, rows: np.ndarray | None = None) -> WorldStep:
        valid = None
        if self.valid_key is not None:
            flags = td.get(self.valid_key).numpy().reshape(self.batch_size)
            valid = None if flags.all() else flags.copy()
        raw = td.get(self.state_key)
        self._check_finite(str(self.state_key), raw, valid)
        state = self._states(raw)
        observation = {"state": torch.from_numpy(state)}
        for key in self.observation_keys:
            observation[str(key)] = self._rows(td.get(key))
            self._check_finite(str(key), observation[str(key)], valid)
        value = td.get(self.reward_key, None)
        reward = (np.zeros(self.batch_size) if value is None
                  else value.numpy().reshape(self.batch_size).astype(np.float64))
        if rows is not None:
            return WorldStep(state[rows], {k: v[rows] for k, v in observation.items()},
                             reward[rows], None if valid is None else valid[rows])
        return WorldStep(state, observation, reward, valid)

    # ----------------------------------------------------------------- world
    def reset(self, rows: np.ndarray) -> WorldStep:
        """Reset members ``rows`` (TorchRL's partial reset with a ``_reset`` mask)."""
        rows = np.asarray(rows, dtype=np.int64)
        if self._root is None or len(rows) == self.batch_size or self.unbatched:
            self._root = self.env.reset()
        else:
            mask = torch.zeros(self.batch_size, dtype=torch.bool)
            mask[torch.from_numpy(rows)] = True
            request = self._root.clone()
            request.set("_reset", mask.reshape(*self.env_batch_size, 1))
            self._root = self.env.reset(request)
        return self._outcome(self._root, rows)

    def step(self, action: np.ndarray) -> WorldStep:
        """One primitive per member; members whose env episode ended are reset by TorchRL."""
        if self._root is None:
            raise RuntimeError("reset the world before stepping it")
        index = np.asarray(action, dtype=np.int64).reshape(self.env_batch_size)
        if self._one_hot_rows is not None:
            value = torch.from_numpy(self._one_hot_rows[index].copy())  # not a view of it
        else:
            value = torch.from_numpy(index)
            if self.action_spec.dtype != torch.long:
                value = value.to(self.action_spec.dtype)
        # The request is the current observation itself (it is not used again), as in
        # TorchRL's rollout, or only what a step reads (``step_keys``).
        request = (self._root if self.step_keys is None
                   else self._root.select(*self.step_keys))
        request.set(self.action_key, value)
        out = self.env.step(request)
        self.steps += 1
        following = out.get("next")
        step = self._outcome(following)
        if self.terminated_key is not None:
            step.terminated = following.get(self.terminated_key).numpy().reshape(
                self.batch_size).copy()
        if self.state_abstraction is not None:
            self._episode.append(self._rows(following.get(self.state_key)).clone())
        if np.count_nonzero(following.get("done").numpy()):  # TorchRL's partial reset of the
            self._root = self.env.maybe_reset(step_mdp(out))  # members whose env episode ended
            step.next_start = self._states(self._root.get(self.state_key))
        else:  # (cheaper than step_and_maybe_reset, which moves and checks at every step)
            self._root = following
        return step

    def end_episode(self) -> None:
        """The state abstraction learns from the episode's step observations (``[B, T, ...]``);
        called by the agent after its own end-of-episode updates."""
        episode, self._episode = self._episode, []
        if self.state_abstraction is not None and episode:
            self.state_abstraction.update(torch.stack(episode, dim=1))

    # ------------------------------------------------------------ state dict
    def _generator(self) -> np.random.Generator | None:
        """The numpy generator of a wrapped gymnasium env (its dynamics' randomness)."""
        inner = getattr(self.env, "_env", None)
        generator = getattr(getattr(inner, "unwrapped", None), "np_random", None)
        return generator if isinstance(generator, np.random.Generator) else None

    def state_dict(self) -> dict[str, Any]:
        """The env's ``state_dict`` and its random state where only the env can read it (a
        gymnasium env's ``np_random``); episodes start from a reset, so that is all a
        bit-exact resume needs."""
        generator = self._generator()
        return {"env": env_state(self.env),
                "np_random": None if generator is None else generator.bit_generator.state,
                "state_abstraction": (None if self.state_abstraction is None
                                      else self.state_abstraction.state_dict())}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; the next call must be a reset (as at an episode's
        start)."""
        if "env" in state:
            load_env_state(self.env, state["env"])
        generator = self._generator()
        if state.get("np_random") is not None and generator is not None:
            generator.bit_generator.state = state["np_random"]
        if self.state_abstraction is not None:
            self.state_abstraction.load_state_dict(state["state_abstraction"])
        self._root = None
        self._episode = []
