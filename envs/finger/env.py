"""SimulatedFingerEnv: the simulated finger as a TorchRL environment
(docs/design.md#simulated-finger).

One finger (``batch_size=[]``). Keys:

- ``state``: long, 0..35, the 6 x 6 bins of the two normalised encoders;
- ``encoders``: float [2], the normalised MCP and PDIP encoder readings (faults included);
- ``mems``: float64 [16, 125], the MEMS window (mV) recorded during the step (at reset: the
  positioning phase's last window);
- with ``positioning_key`` set, the reset also writes the positioning's samples before its
  last window under that key (float64 [16, 125]; outside the observation spec, for a
  transform that consumes it: ``SpectrumTransform(lead_key=...)`` runs the sensor stream
  through them, so the stream has no gap at an episode start);
- ``reward`` [1]: always 0 (curiosity needs none; tasks add their own);
- ``done``/``terminated``/``truncated`` [1]: always False (episodes are cut by tau_e).

Actions: 0..7, the primitives of :data:`~tactile_rl.envs.finger.simulation.PRIMITIVES`.
The finger's physical state lives in the env (it cannot travel in the tensordict), so
``state_dict`` carries everything as extra state: the generator, the MuJoCo state and the
sensor's stream state. A trainer may call :attr:`simulation` (a
:class:`~tactile_rl.envs.finger.simulation.FingerSimulation`) directly for the same trajectories.

Examples:
    >>> env = SimulatedFingerEnv(surface="paper", seed=0)
    >>> env.rollout(2)["next", "mems"].shape
    torch.Size([2, 16, 125])
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from tactile_rl.envs.finger.faults import FaultConfig
from tactile_rl.envs.finger.sensor import N_CHANNELS
from tactile_rl.envs.finger.simulation import (
    PRIMITIVES,
    WINDOW_SAMPLES,
    FingerConfig,
    FingerSimulation,
)


def to_plain(value: Any) -> Any:
    """``value`` with numpy arrays as tagged tensors and numpy scalars as Python numbers, so
    that ``torch.load(weights_only=True)`` reads it (the simulation's state)."""
    if isinstance(value, np.ndarray):
        return {"__ndarray__": torch.from_numpy(value.copy())}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {key: to_plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(to_plain(item) for item in value)
    return value


def from_plain(value: Any) -> Any:
    """The inverse of :func:`to_plain`."""
    if isinstance(value, dict):
        if set(value) == {"__ndarray__"}:
            return value["__ndarray__"].numpy().copy()
        return {key: from_plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(from_plain(item) for item in value)
    return value


def set_finger_specs(env: EnvBase, n_states: int, window_samples: int) -> None:
    """The finger's specs, shared by the simulated and the hardware env: ``state``,
    ``encoders`` [2] in [0, 1], ``mems`` [16, window_samples] float64 (mV, as synthesised or
    received: the spectrum's filter runs in float64); 8 primitives; never done."""
    d = env.device
    env.observation_spec = Composite(
        state=Categorical(n_states, shape=(), dtype=torch.long, device=d),
        encoders=Bounded(0.0, 1.0, shape=(2,), dtype=torch.float32, device=d),
        mems=Unbounded(shape=(N_CHANNELS, window_samples), dtype=torch.float64, device=d),
        shape=(),
    )
    env.action_spec = Categorical(len(PRIMITIVES), shape=(), dtype=torch.long, device=d)
    env.reward_spec = Unbounded(shape=(1,), dtype=torch.float32, device=d)
    flag = Categorical(2, shape=(1,), dtype=torch.bool, device=d)
    env.done_spec = Composite(done=flag.clone(), terminated=flag.clone(),
                              truncated=flag.clone(), shape=())


class SimulatedFingerEnv(EnvBase):
    """The tendon-driven finger with its 2x2 MEMS array over one surface.

    Args:
        config: the finger's configuration (defaults: docs/design.md#finger-primitives).
        surface: surface name; overrides ``config.surface`` when given.
        faults: injected faults; overrides ``config.faults`` when given.
        seed: seed of start positions, faults and sensor noise.
        positioning_key: where a reset writes the positioning's samples before its window
            (module doc); None: it does not.
        device: TorchRL device (the simulation runs on the CPU).
    """

    batch_locked = True

    def __init__(self, config: FingerConfig | None = None, *, surface: str | None = None,
                 faults: FaultConfig | None = None, seed: int | None = None,
                 positioning_key: str | None = None,
                 device: str | torch.device = "cpu") -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self.positioning_key = positioning_key
        config = config if config is not None else FingerConfig()
        if surface is not None:
            config = dataclasses.replace(config, surface=surface)
        if faults is not None:
            config = dataclasses.replace(config, faults=faults)
        self.config = config
        self.simulation = FingerSimulation(config, seed=0 if seed is None else seed)
        self._make_spec()
        if seed is not None:
            self.set_seed(seed)

    def _make_spec(self) -> None:
        set_finger_specs(self, self.config.n_states, WINDOW_SAMPLES)

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.simulation.seed(int(seed))

    def _observation(self, encoders: np.ndarray, state: int, mems: np.ndarray) -> dict[str, Any]:
        flag = torch.zeros(1, dtype=torch.bool, device=self.device)
        return {
            "state": torch.tensor(state, dtype=torch.long, device=self.device),
            "encoders": torch.as_tensor(encoders, dtype=torch.float32, device=self.device),
            "mems": torch.as_tensor(mems, dtype=torch.float64, device=self.device),
            "done": flag, "terminated": flag.clone(), "truncated": flag.clone(),
        }

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        encoders, state, mems = self.simulation.reset()
        out = self._observation(encoders, state, mems)
        if self.positioning_key is not None:
            positioning = self.simulation.last_positioning
            assert positioning is not None
            out[self.positioning_key] = torch.as_tensor(positioning[:, :-WINDOW_SAMPLES],
                                                        device=self.device)
        return TensorDict(out, batch_size=(), device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = int(tensordict.get("action").item())
        encoders, state, mems = self.simulation.step(action)
        out = self._observation(encoders, state, mems)
        out["reward"] = torch.zeros(1, dtype=torch.float32, device=self.device)
        return TensorDict(out, batch_size=(), device=self.device)

    # The finger's physics and the generators are in no state_dict by themselves
    # (docs/design.md#torchrl-facts).
    def get_extra_state(self) -> dict[str, Any]:
        return to_plain(self.simulation.get_state())

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.simulation.set_state(from_plain(state))
