"""A small test env that emits windows of a continuous multi-channel sinusoid stream.

Channel c of batch element b reads ``offset[b, c] + amplitude[b, c] sin(2 pi f[b, c] n / fs)``
at sample n, counted from that element's last reset; every step emits the next
``window_length`` samples as ``mems`` ``[*batch, C, T]``. A partial reset restarts only the
named elements (the others keep their position and their current window).

With ``continuous``, a reset does not restart the signal: like a sensor that runs on between
episodes, the stream goes on, and the reset first records ``lead_samples`` more samples
(written under ``lead_key``, outside the spec, for a transform to consume), then the reset's
window. ``lost`` names (by 0-based step) the steps whose window is marked lost
(``window_valid`` False); with ``lost`` the env has that observation.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase


class SinusoidWindowEnv(EnvBase):
    """Windows of sinusoids at fixed frequencies; the action is ignored.

    Args:
        frequency_hz: ``[*batch, C]`` tone frequency of each channel (Hz).
        amplitude: ``[*batch, C]`` tone amplitude.
        offset: ``[*batch, C]`` constant added (a sensor offset).
        sample_rate_hz: Sampling rate (Hz).
        window_length: Samples per window T.
    """

    batch_locked = True

    def __init__(self, frequency_hz: Tensor, amplitude: Tensor, offset: Tensor, *,
                 sample_rate_hz: float = 380.0, window_length: int = 125,
                 continuous: bool = False, lead_samples: int = 0, lead_key: str = "lead",
                 lost: tuple[int, ...] | None = None) -> None:
        batch_size = torch.Size(frequency_hz.shape[:-1])
        super().__init__(batch_size=batch_size)
        self.frequency_hz = frequency_hz.to(torch.float64)
        self.amplitude = amplitude.to(torch.float64)
        self.offset = offset.to(torch.float64)
        self.sample_rate_hz = float(sample_rate_hz)
        self.window_length = int(window_length)
        self.position = torch.zeros(batch_size, dtype=torch.long)  # next sample index
        self.continuous, self.lead_samples, self.lead_key = continuous, lead_samples, lead_key
        self.lost, self.steps = lost, 0
        channels = frequency_hz.shape[-1]
        self.observation_spec = Composite(
            mems=Unbounded(shape=(*batch_size, channels, self.window_length),
                           dtype=torch.float32),
            shape=batch_size)
        if lost is not None:
            spec = self.observation_spec.clone()
            spec["window_valid"] = Categorical(2, shape=(*batch_size, 1), dtype=torch.bool)
            self.observation_spec = spec
        self.action_spec = Categorical(2, shape=batch_size, dtype=torch.long)
        self.reward_spec = Unbounded(shape=(*batch_size, 1), dtype=torch.float32)

    def signal(self, start: Tensor, length: int) -> Tensor:
        """``[*batch, C, length]`` float64 samples from ``start`` ``[*batch]`` on."""
        n = start[..., None, None] + torch.arange(length)  # [*B, 1, L]
        phase = 2.0 * math.pi * self.frequency_hz[..., None] * n / self.sample_rate_hz
        return self.offset[..., None] + self.amplitude[..., None] * torch.sin(phase)

    def _window(self, start: Tensor) -> Tensor:
        return self.signal(start, self.window_length).to(torch.float32)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: object
               ) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:
            reset = torch.ones(self.batch_size, dtype=torch.bool)
        reset = reset.reshape(self.batch_size)
        if self.continuous:  # the stream runs on: the lead, then the reset's window
            lead = self.signal(self.position, self.lead_samples).to(torch.float32)
            self.position = self.position + self.lead_samples
            out = self._step(TensorDict(batch_size=self.batch_size), count=False)
            del out["reward"]
            if self.lead_samples:
                out[self.lead_key] = lead
            return out
        # Restarted elements emit samples [0, T); the others re-emit their current window.
        current = (self.position - self.window_length).clamp_min(0)
        start = torch.where(reset, torch.zeros_like(current), current)
        self.position = torch.where(reset, torch.full_like(current, self.window_length),
                                    self.position)
        done = torch.zeros((*self.batch_size, 1), dtype=torch.bool)
        out = TensorDict(mems=self._window(start), done=done, terminated=done.clone(),
                         batch_size=self.batch_size)
        if self.lost is not None:
            out["window_valid"] = torch.ones((*self.batch_size, 1), dtype=torch.bool)
        return out

    def _step(self, tensordict: TensorDictBase, count: bool = True) -> TensorDictBase:
        window = self._window(self.position)
        self.position = self.position + self.window_length
        done = torch.zeros((*self.batch_size, 1), dtype=torch.bool)
        out = TensorDict(mems=window, reward=torch.zeros((*self.batch_size, 1)), done=done,
                         terminated=done.clone(), batch_size=self.batch_size)
        if self.lost is not None:
            valid = not (count and self.steps in self.lost)
            out["window_valid"] = torch.full((*self.batch_size, 1), valid)
        self.steps += int(count)
        return out

    def _set_seed(self, seed: int | None) -> None:
        """Deterministic: nothing to seed."""
