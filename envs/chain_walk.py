"""The noisy restricted chain walk of the paper's section 3.1 (DESIGN 2.7).

States are numbered from 0 here: state i is the paper's state i + 1, so the paper's goal
region 16..20 is ``range(15, 20)``. Action 0 moves left, 1 moves right; a primitive has the
reverse effect with probability ``p_reverse`` and no effect with probability ``p_stay``;
the ends reflect. The ``sensor`` reading (the abstractor's input) is the state, replaced
with probability ``p_sensor_noise`` by a state drawn uniformly from all n.

The dynamics are written once, :func:`chain_walk_step`, a pure function on batched arrays.
:class:`ChainWalk` is B walks as the engine steps them (each walk draws from its own stream,
so it follows the same trajectory whatever the batch around it), and :class:`ChainWalkEnv`,
the TorchRL ``EnvBase``, steps a :class:`ChainWalk`: a TorchRL user sees exactly what the
agent trains on.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from tactile_rl.agent.streams import UniformStreams, pick
from tactile_rl.agent.world import WorldStep
from tactile_rl.config import check_unit_interval

LEFT, RIGHT = 0, 1
ACTION_NAMES = ("left", "right")


def _paper_goal() -> tuple[int, ...]:
    return tuple(range(15, 20))


@dataclass(frozen=True)
class ChainWalkConfig:
    """The chain walk's parameters (section 3.1.1)."""

    n_states: int = 20
    """Number of states n (the paper: 20)."""
    p_reverse: float = 0.1
    """Probability that a primitive has the reverse effect."""
    p_stay: float = 0.1
    """Probability that a primitive has no effect."""
    p_sensor_noise: float = 0.1
    """Probability that the sensor reads a uniformly drawn state instead of the true one."""
    start_state: int = 0
    """State at reset (0-based; the paper's state 1)."""
    goal_states: tuple[int, ...] = field(default_factory=_paper_goal)
    """States whose arrival pays the external reward 1 (0-based; the paper's 16..20)."""

    def __post_init__(self) -> None:
        if int(self.n_states) != self.n_states or self.n_states < 2:
            raise ValueError(f"n_states must be an integer >= 2, got {self.n_states!r}")
        check_unit_interval("p_reverse", self.p_reverse)
        check_unit_interval("p_stay", self.p_stay)
        check_unit_interval("p_sensor_noise", self.p_sensor_noise)
        if self.p_reverse + self.p_stay > 1.0:
            raise ValueError(
                f"p_reverse + p_stay must be <= 1, got {self.p_reverse} + {self.p_stay}")
        if not 0 <= self.start_state < self.n_states:
            raise ValueError(
                f"start_state must be in [0, {self.n_states}), got {self.start_state!r}")
        object.__setattr__(self, "goal_states", tuple(int(g) for g in self.goal_states))
        bad = [g for g in self.goal_states if not 0 <= g < self.n_states]
        if bad:
            raise ValueError(f"goal_states must lie in [0, {self.n_states}), got {bad}")


def chain_walk_step(state: np.ndarray, action: np.ndarray, draws: np.ndarray,
                    config: ChainWalkConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One primitive per walk: the chain's dynamics (section 3.1.1).

    Args:
        state, action: int64 ``[B]`` (action 0 = left, 1 = right).
        draws: ``[3, B]`` uniforms in [0, 1): the move, whether the sensor is noisy, and the
            noisy reading.

    Returns:
        ``(next_state, sensor, reward)``, each ``[B]``; reward 1.0 on arriving in a goal state.
    """
    move = np.where(action == RIGHT, 1, -1)
    move = np.where(draws[0] < config.p_reverse, -move, move)
    stay = (draws[0] >= config.p_reverse) & (draws[0] < config.p_reverse + config.p_stay)
    move = np.where(stay, 0, move)
    next_state = np.minimum(np.maximum(state + move, 0), config.n_states - 1)
    noisy = draws[1] < config.p_sensor_noise
    sensor = np.where(noisy, pick(draws[2], np.full(state.shape, config.n_states)), next_state)
    return next_state, sensor, _goal_reward(config)[next_state]


@functools.lru_cache(maxsize=32)
def _goal_reward(config: ChainWalkConfig) -> np.ndarray:
    """``[n]`` the external reward for arriving in each state (1.0 in the goal region)."""
    reward = np.zeros(config.n_states)
    reward[list(config.goal_states)] = 1.0
    reward.setflags(write=False)
    return reward


class ChainWalk:
    """``len(seeds)`` chain walks stepped together (the engine's world, DESIGN 2.10).

    Observations: ``state`` (the true state) and ``sensor`` (the noisy reading), long
    ``[B]``. A reset puts walks at the start state, where the reading is the state itself.
    """

    n_primitives = 2

    def __init__(self, config: ChainWalkConfig | None = None, seeds: Sequence[int] = (0,)) -> None:
        self.config = config if config is not None else ChainWalkConfig()
        self.n_states = self.config.n_states
        self.streams = UniformStreams(seeds)
        self.batch_size = len(seeds)
        self.state = np.full(self.batch_size, self.config.start_state, dtype=np.int64)
        self._all = np.arange(self.batch_size)

    def reset(self, rows: np.ndarray) -> WorldStep:
        """Put walks ``rows`` back at the start state."""
        self.state[rows] = self.config.start_state
        state = self.state[rows].copy()
        reading = torch.from_numpy(state)
        return WorldStep(state, {"state": reading, "sensor": reading}, np.zeros(len(state)))

    def step(self, action: np.ndarray) -> WorldStep:
        """Apply one primitive per walk (``[B]``, 0 left, 1 right)."""
        draws = self.streams.take_many(3)
        self.state, sensor, reward = chain_walk_step(self.state, np.asarray(action), draws,
                                                     self.config)
        return WorldStep(self.state.copy(), {"state": torch.from_numpy(self.state.copy()),
                                             "sensor": torch.from_numpy(sensor)}, reward)

    def state_dict(self) -> dict[str, Any]:
        streams = self.streams.state_dict()
        return {"generators": streams["generators"],
                "buffer": torch.from_numpy(streams["buffer"]),
                "position": torch.from_numpy(streams["position"]),
                "state": torch.from_numpy(self.state.copy())}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.streams.load_state_dict({"generators": state["generators"],
                                      "buffer": state["buffer"].numpy(),
                                      "position": state["position"].numpy()})
        self.state[...] = state["state"].numpy()


class ChainWalkEnv(EnvBase):
    """The chain walk as a TorchRL environment with ``batch_size=[N]`` independent walks.

    Keys: ``state`` and ``sensor`` (long), ``reward`` ([*B, 1] float, the external reward),
    and ``done``/``terminated``/``truncated`` (always False: episodes are cut by the agent's
    tau_e). The state travels in the tensordict; each step calls :func:`chain_walk_step`
    through a :class:`ChainWalk` whose walk i draws from a stream seeded ``seed + i``, whose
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

    # The streams' state is in no state_dict by itself (DESIGN 5): carry it as extra state.
    def get_extra_state(self) -> dict[str, Any]:
        return self.walks.state_dict()

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.walks.load_state_dict(state)
