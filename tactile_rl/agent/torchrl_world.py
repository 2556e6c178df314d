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

``state_dict`` holds the env's own ``state_dict`` (a ``TransformedEnv``'s includes its
transforms' buffers and its base env's extra state) and, for a gymnasium env, its generator.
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
    """

    def __init__(self, env: EnvBase, state_key: str = "observation",
                 valid_key: str | None = None,
                 observation_keys: tuple[str, ...] | None = None,
                 step_keys: tuple[str, ...] | None = None) -> None:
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
        self.n_states = _discrete_size(self.state_spec, f"{state_key!r} observation")
        self.action_spec = env.full_action_spec[env.action_key]
        self.n_primitives = _discrete_size(self.action_spec, "action")
        self.one_hot_actions = isinstance(self.action_spec, OneHot)
        if valid_key is not None and valid_key not in observation_spec:
            raise ValueError(f"the env has no observation {valid_key!r} (valid_key); its "
                             f"observations: {', '.join(map(str, observation_spec.keys()))}")
        self.valid_key = valid_key
        if observation_keys is None:
            self.observation_keys = [key for key in observation_spec if key != state_key]
        else:
            missing = [key for key in observation_keys if key not in observation_spec]
            if missing:
                raise ValueError(f"the env has no observation {missing[0]!r}; its observations: "
                                 f"{', '.join(map(str, observation_spec.keys()))}")
            self.observation_keys = list(observation_keys)
        self.step_keys = None if step_keys is None else list(step_keys)
        self.reward_key = env.reward_key
        self._root: TensorDictBase | None = None

    # --------------------------------------------------------------- helpers
    def _states(self, value: Tensor) -> np.ndarray:
        if isinstance(self.state_spec, OneHot):
            value = value.argmax(dim=-1)
        return value.reshape(self.batch_size).numpy().astype(np.int64)

    def _outcome(self, td: TensorDictBase, rows: np.ndarray | None = None) -> WorldStep:
        state = self._states(td.get(self.state_key))
        observation = {"state": torch.from_numpy(state)}
        for key in self.observation_keys:
            value = td.get(key)
            observation[str(key)] = value.reshape(self.batch_size, *value.shape[
                len(self.env_batch_size):])
        value = td.get(self.reward_key, None)
        reward = (np.zeros(self.batch_size) if value is None
                  else value.reshape(self.batch_size).double().numpy())
        valid = None
        if self.valid_key is not None:
            flags = td.get(self.valid_key).reshape(self.batch_size).numpy()
            valid = None if flags.all() else flags.copy()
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
        index = torch.from_numpy(np.asarray(action, dtype=np.int64)).reshape(self.env_batch_size)
        value = (torch.nn.functional.one_hot(index, self.n_primitives).to(self.action_spec.dtype)
                 if self.one_hot_actions else index.to(self.action_spec.dtype))
        # The request is the current observation itself (it is not used again), as in
        # TorchRL's rollout, or only what a step reads (``step_keys``).
        request = (self._root if self.step_keys is None
                   else self._root.select(*self.step_keys))
        request.set(self.action_key, value)
        out = self.env.step(request)
        following = out.get("next")
        step = self._outcome(following)
        done = following.get("done")
        if bool(done.any()):  # TorchRL's partial reset of the members whose episode ended
            self._root = self.env.maybe_reset(step_mdp(out))
            step.next_start = self._states(self._root.get(self.state_key))
        else:
            self._root = following
        return step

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
                "np_random": None if generator is None else generator.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; the next call must be a reset (as at an episode's
        start)."""
        if "env" in state:
            load_env_state(self.env, state["env"])
        generator = self._generator()
        if state.get("np_random") is not None and generator is not None:
            generator.bit_generator.state = state["np_random"]
        self._root = None
