"""The abstractor's buffer of the last observations: a TorchRL ``ReplayBuffer``
(docs/design.md#torchrl).

The paper retrains its k-means "every reinforcement learning episode on a buffer of the last
500 observations" (section 3.2.1). The buffer is a ``ReplayBuffer`` over a
``LazyTensorStorage`` (a ring: the newest observations overwrite the oldest). It is an
``nn.Module`` whose contents travel in its extra state, so ``state_dict`` /
``load_state_dict`` restore it exactly, and a checkpoint holds only tensors and plain values
(``torch.load(weights_only=True)`` reads it).
"""

from __future__ import annotations

import warnings
from typing import Any

import torch
from torch import Tensor, nn
from torchrl.data import LazyTensorStorage, ReplayBuffer


class ObservationBuffer(nn.Module):
    """The last ``capacity`` observations of ``num_features`` values each, oldest first.

    Observations are stored in float64. :meth:`contents` returns them in the order they
    arrived, whatever the ring's slot layout, so everything computed from the buffer depends
    only on which observations it holds and in what order.

    Args:
        capacity: How many observations are kept (the paper: 500).
        num_features: The length D of one observation.

    Examples:
        >>> buffer = ObservationBuffer(3, 2)
        >>> buffer.extend(torch.arange(8.0).reshape(4, 2))
        >>> buffer.contents()[:, 0].tolist()
        [2.0, 4.0, 6.0]
    """

    def __init__(self, capacity: int, num_features: int) -> None:
        super().__init__()
        if int(capacity) != capacity or capacity < 1:
            raise ValueError(f"buffer capacity must be an integer >= 1, got {capacity!r}")
        if int(num_features) != num_features or num_features < 1:
            raise ValueError(f"num_features must be an integer >= 1, got {num_features!r}")
        self.capacity = int(capacity)
        self.num_features = int(num_features)
        self._replay = self._new_replay_buffer()

    def _new_replay_buffer(self) -> ReplayBuffer:
        return ReplayBuffer(storage=LazyTensorStorage(self.capacity))

    def __len__(self) -> int:
        return len(self._replay)

    def extend(self, observations: Tensor, warn_level: int = 3) -> None:
        """Append ``[N, D]`` observations (only the last ``capacity`` of a longer batch stay,
        with a ``UserWarning``).

        Args:
            observations: ``[N, D]``.
            warn_level: ``stacklevel`` of that warning (default: the caller of the
                abstractor's ``update``, which calls this).
        """
        if observations.dim() != 2 or observations.shape[1] != self.num_features:
            raise ValueError(f"observations must have shape [N, {self.num_features}], "
                             f"got {list(observations.shape)}")
        if observations.shape[0] == 0:
            return
        if observations.shape[0] > self.capacity:
            warnings.warn(
                f"{observations.shape[0]} observations given but the buffer keeps only the "
                f"last {self.capacity} (buffer_size): the first "
                f"{observations.shape[0] - self.capacity} are dropped; pass buffer_size >= "
                f"{observations.shape[0]} to keep them all", UserWarning, stacklevel=warn_level)
        self._replay.extend(observations[-self.capacity:].detach().to(torch.float64).cpu())

    def contents(self) -> Tensor:
        """``[n, D]`` float64, the observations held, oldest first (a new tensor)."""
        n = len(self._replay)
        if n == 0:
            return torch.zeros(0, self.num_features, dtype=torch.float64)
        slots = self._replay.storage[:n]  # [n, D] in slot order
        if n < self.capacity:
            return slots.clone()
        cursor = int(self._replay.writer.state_dict()["_cursor"])  # next slot = the oldest
        return torch.cat([slots[cursor:], slots[:cursor]])

    def get_extra_state(self) -> dict[str, Any]:
        return {"capacity": self.capacity, "observations": self.contents()}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        observations = state["observations"]
        if state.get("capacity") != self.capacity:
            raise ValueError(f"this checkpoint's observation buffer holds up to "
                             f"{state.get('capacity')} observations, this one {self.capacity}")
        if observations.dim() != 2 or observations.shape[1] != self.num_features:
            raise ValueError(f"this checkpoint's observations have shape "
                             f"{list(observations.shape)}, this buffer takes [N, "
                             f"{self.num_features}]")
        self._replay = self._new_replay_buffer()
        self.extend(observations)
