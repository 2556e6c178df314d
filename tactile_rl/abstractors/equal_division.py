"""The chain walk's abstractor: equal division of the states seen so far (section 3.1.1)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from tactile_rl.abstractors.base import Abstractor
from tactile_rl.kernels.tabular_episode import equal_division, equal_division_update


class EqualDivision(Abstractor):
    """Divides the range of states seen so far into ``num_clusters`` equal parts.

    The range ``[low, high]`` grows with the true states passed to :meth:`update`; a
    (noisy) reading is clipped into it and binned: cluster ``floor((x - low) k / (high - low
    + 1))``, so with states 0..19 and k = 4 the regions are 0-4, 5-9, 10-14 and 15-19. Before
    the first update every reading is cluster 0. Buffers may carry leading agent dims.

    Examples:
        >>> abstractor = EqualDivision(4)
        >>> abstractor.update(torch.arange(20))
        >>> abstractor(torch.tensor([0, 4, 5, 19, 30])).tolist()
        [0, 0, 1, 3, 3]
    """

    kind = "equal-division"

    low: Tensor  # [*B] smallest state seen
    high: Tensor  # [*B] largest state seen
    seen: Tensor  # [*B] bool, whether any state was seen

    def __init__(self, num_clusters: int, batch_shape: Sequence[int] = ()) -> None:
        super().__init__(num_clusters)
        shape = tuple(batch_shape)
        self.register_buffer("low", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("high", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("seen", torch.zeros(shape, dtype=torch.bool))

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self._ranges()[0].shape

    def forward(self, x: Tensor) -> Tensor:
        """``x`` of shape ``[*B]`` or ``[*B, N]`` (then the range broadcasts over N).

        Computed by the compiled :func:`tactile_rl.kernels.tabular_episode.equal_division` (the
        engine's compiled episode bins with it too) on the buffers' memory: the agent
        classifies one reading per agent at every step, where torch's per-op cost would
        dominate.
        """
        values = np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float64)
        low, high, seen = self._ranges()
        if values.ndim > low.ndim:
            low, high, seen = low[..., None], high[..., None], seen[..., None]
        flat = values.reshape(-1)
        out = np.empty(flat.shape[0], dtype=np.int64)
        spread = [buffer.reshape(-1) if buffer.shape == values.shape  # one value per range
                  else np.ascontiguousarray(np.broadcast_to(buffer, values.shape)).reshape(-1)
                  for buffer in (low, high, seen)]
        equal_division(flat, spread[0], spread[1], spread[2], self.num_clusters, out)
        return torch.from_numpy(out.reshape(values.shape))

    def _ranges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """NumPy views of ``low``, ``high`` and ``seen``, made once."""
        return (self.numpy_view("low", lambda: self.low.numpy()),
                self.numpy_view("high", lambda: self.high.numpy()),
                self.numpy_view("seen", lambda: self.seen.numpy()))

    def bins(self, members: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``low``, ``high`` and ``seen`` as NumPy views ``[members]`` (the engine's compiled
        episode classifies with them)."""
        low, high, seen = self._ranges()
        if low.size != members:
            raise ValueError(f"the abstractor holds {low.size} ranges, not {members}")
        return low.reshape(members), high.reshape(members), seen.reshape(members)

    def update(self, observations: Tensor) -> None:
        """Grow the range with true states of shape ``[*B, N]`` (or ``[N]`` unbatched)."""
        values = np.asarray(observations.detach().cpu().numpy(), dtype=np.float64)
        low, high, seen = self._ranges()
        equal_division_update(values.reshape(low.size, -1), low.reshape(-1), high.reshape(-1),
                              seen.reshape(-1))

    def boundaries(self) -> Tensor:
        """``[*B, k + 1]`` the region edges in state units (edge i starts region i)."""
        steps = torch.arange(self.num_clusters + 1, dtype=torch.float64) / self.num_clusters
        width = (self.high - self.low + 1.0).unsqueeze(-1)
        return self.low.unsqueeze(-1) + steps * width

    def centres(self) -> Tensor:
        edges = self.boundaries()
        return (edges[..., 1:] + edges[..., :-1]) / 2.0 - 0.5
