"""The noisy restricted chain walk of the paper's section 3.1 (docs/design.md#chain-walk).

States are numbered from 0 here: state i is the paper's state i + 1, so the paper's goal
region 16..20 is ``range(15, 20)``. Action 0 moves left, 1 moves right; a primitive has the
reverse effect with probability ``p_reverse`` and no effect with probability ``p_stay``;
the ends reflect. The ``sensor`` reading (the abstractor's input) is the state, replaced
with probability ``p_sensor_noise`` by a state drawn uniformly from all n.

Its configuration, :class:`ChainWalkConfig`, is light to import
(:mod:`tactile_rl.envs.chain_walk_config`). The dynamics are written once, as tables
(:func:`chain_walk_tables`, a :class:`tactile_rl.agent.tabular_world.WorldTables`).
:class:`ChainWalk` is B walks as the engine steps them (a
:class:`tactile_rl.agent.tabular_world.TabularWorld`: each walk draws from its own stream, so
it follows the same trajectory whatever the batch around it, and the engine runs its episodes
compiled), and :class:`ChainWalkEnv`, the TorchRL ``EnvBase``, steps a :class:`ChainWalk`: a
TorchRL user sees exactly what the agent trains on.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from tactile_rl.agent.tabular_world import TabularWorld, WorldTables
from tactile_rl.envs.chain_walk_config import ChainWalkConfig

LEFT, RIGHT = 0, 1
ACTION_NAMES = ("left", "right")


def chain_walk_tables(config: ChainWalkConfig) -> WorldTables:
    """The chain's dynamics (section 3.1.1) as tables: from each state, a primitive has the
    reverse effect, no effect, or its own effect (in this order, with probabilities
    ``p_reverse``, ``p_stay`` and the rest), the ends reflecting; arriving in a goal state
    pays 1."""
    return _chain_walk_tables(config)


@functools.lru_cache(maxsize=32)
def _chain_walk_tables(config: ChainWalkConfig) -> WorldTables:
    n = config.n_states
    next_state = np.empty((n, 2, 3), dtype=np.int64)
    for s in range(n):
        for action, move in ((LEFT, -1), (RIGHT, 1)):
            for outcome, effect in enumerate((-move, 0, move)):
                next_state[s, action, outcome] = min(max(s + effect, 0), n - 1)
    cumulative = np.empty((n, 2, 3))
    cumulative[..., 0] = config.p_reverse
    cumulative[..., 1] = config.p_reverse + config.p_stay
    cumulative[..., 2] = np.inf  # the remaining probability: the primitive's own effect
    reward = np.zeros(n)
    reward[list(config.goal_states)] = 1.0
    return WorldTables(next_state, cumulative, reward, config.p_sensor_noise,
                       config.start_state)


class ChainWalk(TabularWorld):
    """``len(seeds)`` chain walks stepped together (the engine's world, docs/design.md#torchrl).

    Observations: ``state`` (the true state) and ``sensor`` (the noisy reading), long
    ``[B]``. A reset puts walks at the start state, where the reading is the state itself.
    """

    n_primitives = 2

    def __init__(self, config: ChainWalkConfig | None = None, seeds: Sequence[int] = (0,)) -> None:
        self.config = config if config is not None else ChainWalkConfig()
        super().__init__(chain_walk_tables(self.config), seeds)


class ChainWalkEnv(EnvBase):
    """The chain walk as a TorchRL environment with ``batch_size=[N]`` independent walks.

    Keys: ``state`` and ``sensor`` (long), ``reward`` ([*B, 1] float, the external reward),
    and ``done``/``terminated``/``truncated`` (always False: episodes are cut by the agent's
    tau_e). The state travels in the tensordict; each step steps a
    :class:`ChainWalk` whose walk i draws from a stream seeded ``seed + i``, whose
    state ``state_dict`` saves.

    Examples:
        >>> env = ChainWalkEnv(batch_size=[2], seed=0)
        >>> env.rollout(3, break_when_any_done=False)["next", "state"].shape
        torch.Size([2, 3])
    """

    batch_locked = True

    def __init__(
        self,
        config: ChainWalkConfig | None = None,
        *,
        batch_size: Sequence[int] = (),
        seed: int | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size(batch_size))
        self.config = config if config is not None else ChainWalkConfig()
        self.n_walks = int(np.prod(tuple(self.batch_size), dtype=np.int64))
        self.walks = ChainWalk(self.config, range(self.n_walks))
        self._make_spec()
        if seed is not None:
            self.set_seed(seed)

    def _make_spec(self) -> None:
        shape = self.batch_size
        n = self.config.n_states
        self.observation_spec = Composite(
            state=Categorical(n, shape=shape, dtype=torch.long, device=self.device),
            sensor=Categorical(n, shape=shape, dtype=torch.long, device=self.device),
            shape=shape,
        )
        self.action_spec = Categorical(2, shape=shape, dtype=torch.long, device=self.device)
        self.reward_spec = Unbounded(shape=(*shape, 1), dtype=torch.float32, device=self.device)
        flag = Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(done=flag.clone(), terminated=flag.clone(),
                                   truncated=flag.clone(), shape=shape)

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.walks = ChainWalk(self.config, [int(seed) + i for i in range(self.n_walks)])

    def _done_flags(self) -> dict[str, Tensor]:
        flag = torch.zeros((*self.batch_size, 1), dtype=torch.bool)
        return {"done": flag, "terminated": flag.clone(), "truncated": flag.clone()}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        # On a partial reset (a `_reset` mask) TorchRL keeps the unmasked walks' entries.
        self.walks.reset(np.arange(self.n_walks))
        state = torch.from_numpy(self.walks.state.copy()).reshape(self.batch_size)
        return TensorDict({"state": state, "sensor": state.clone(), **self._done_flags()},
                          batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        # The tensordict carries the state: the walks take it from there.
        self.walks.state[...] = tensordict.get("state").reshape(-1).numpy()
        step = self.walks.step(tensordict.get("action").reshape(-1).numpy())
        reward = torch.from_numpy(step.reward).to(torch.float32)
        return TensorDict(
            {"state": step.observation["state"].reshape(self.batch_size),
             "sensor": step.observation["sensor"].reshape(self.batch_size),
             "reward": reward.reshape(*self.batch_size, 1), **self._done_flags()},
            batch_size=self.batch_size, device=self.device)

    # The streams' state is in no state_dict by itself (docs/design.md#torchrl-facts): carry it as
    # extra state.
    def get_extra_state(self) -> dict[str, Any]:
        return self.walks.state_dict()

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.walks.load_state_dict(state)
