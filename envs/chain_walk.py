"""The noisy restricted chain walk of the paper's section 3.1 (DESIGN 2.7).

States are numbered from 0 here: state i is the paper's state i + 1, so the paper's goal
region 16..20 is ``range(15, 20)``. Action 0 moves left, 1 moves right; a primitive has the
reverse effect with probability ``p_reverse`` and no effect with probability ``p_stay``;
the ends reflect. The ``sensor`` reading (the abstractor's input) is the state, replaced
with probability ``p_sensor_noise`` by a state drawn uniformly from all n.

Two paths give the same trajectories for the same seed: :class:`ChainWalkEnv` (a TorchRL
``EnvBase``, batched over N independent agents) and the plain-torch functions
:func:`chain_walk_reset` and :func:`chain_walk_step`, which the agent's inner loop calls
directly (a TorchRL ``step`` costs ~370 us whatever the batch; DESIGN 4).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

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


def _sensor(state: Tensor, config: ChainWalkConfig, generator: torch.Generator) -> Tensor:
    """The abstractor's input: the state, or with p_sensor_noise a uniform random state."""
    noisy = torch.rand(state.shape, generator=generator) < config.p_sensor_noise
    random_state = torch.randint(config.n_states, state.shape, generator=generator)
    return torch.where(noisy, random_state, state)


def chain_walk_reset(batch_shape: Sequence[int], config: ChainWalkConfig,
                     generator: torch.Generator) -> tuple[Tensor, Tensor]:
    """Plain-torch reset: ``(state, sensor)``, both long of shape ``batch_shape``."""
    state = torch.full(tuple(batch_shape), config.start_state, dtype=torch.long)
    return state, _sensor(state, config, generator)


def chain_walk_step(state: Tensor, action: Tensor, config: ChainWalkConfig,
                    generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
    """Plain-torch batched step.

    Args:
        state, action: long tensors of the same shape (action 0 = left, 1 = right).

    Returns:
        ``(next_state, sensor, reward)``; reward is float, 1 on arriving in a goal state.
    """
    draw = torch.rand(state.shape, generator=generator)
    move = torch.where(action == RIGHT, 1, -1)
    move = torch.where(draw < config.p_reverse, -move, move)
    stay = (draw >= config.p_reverse) & (draw < config.p_reverse + config.p_stay)
    move = torch.where(stay, 0, move)
    next_state = (state + move).clamp(0, config.n_states - 1)
    sensor = _sensor(next_state, config, generator)
    goal = torch.tensor(config.goal_states, dtype=torch.long)
    reward = torch.isin(next_state, goal).to(torch.float32)
    return next_state, sensor, reward


class ChainWalkEnv(EnvBase):
    """The chain walk as a TorchRL environment with ``batch_size=[N]`` independent agents.

    Keys: ``state`` and ``sensor`` (long), ``reward`` ([*B, 1] float, the external reward),
    and ``done``/``terminated``/``truncated`` (always False: episodes are cut by the agent's
    tau_e). The state travels in the tensordict; the env holds only its own
    ``torch.Generator``, whose state ``state_dict`` saves.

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
        self.generator = torch.Generator()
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
        self.generator.manual_seed(int(seed))

    def _done_flags(self) -> dict[str, Tensor]:
        flag = torch.zeros((*self.batch_size, 1), dtype=torch.bool)
        return {"done": flag, "terminated": flag.clone(), "truncated": flag.clone()}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        # Every agent draws its reset; on a partial reset (a `_reset` mask) TorchRL keeps the
        # unmasked agents' entries of the input, so the draws stay the same either way.
        state, sensor = chain_walk_reset(self.batch_size, self.config, self.generator)
        return TensorDict({"state": state, "sensor": sensor, **self._done_flags()},
                          batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        # The tensordict carries the state: the env itself holds only its generator.
        state = tensordict.get("state").reshape(self.batch_size)
        action = tensordict.get("action").reshape(self.batch_size)
        next_state, sensor, reward = chain_walk_step(state, action, self.config, self.generator)
        return TensorDict(
            {"state": next_state, "sensor": sensor, "reward": reward.unsqueeze(-1),
             **self._done_flags()},
            batch_size=self.batch_size, device=self.device)

    # The generator's state is in no state_dict by itself (DESIGN 5): carry it as extra state.
    def get_extra_state(self) -> dict[str, Any]:
        return {"generator": self.generator.get_state()}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.generator.set_state(state["generator"])
