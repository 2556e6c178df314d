"""The chain walk's abstractor: equal division of the states seen so far (section 3.1.1)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from tactile_rl.abstractors.base import Abstractor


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
        return tuple(self.low.shape)

    def forward(self, x: Tensor) -> Tensor:
        """``x`` of shape ``[*B]`` or ``[*B, N]`` (then the range broadcasts over N).

        Computed in NumPy on the buffers' memory: the agent classifies one reading per agent
        at every step, where torch's per-op cost would dominate.
        """
        values = x.detach().cpu().numpy().astype(np.float64)
        low, high, seen = self.low.numpy(), self.high.numpy(), self.seen.numpy()
        if values.ndim > low.ndim:
            low, high, seen = low[..., None], high[..., None], seen[..., None]
        clipped = np.minimum(np.maximum(values, low), high)
        cluster = np.floor((clipped - low) * self.num_clusters / (high - low + 1.0))
        cluster = np.minimum(np.maximum(cluster.astype(np.int64), 0), self.num_clusters - 1)
        return torch.from_numpy(np.where(seen, cluster, 0))

    def update(self, observations: Tensor) -> None:
        """Grow the range with true states of shape ``[*B, N]`` (or ``[N]`` unbatched)."""
        obs = observations.to(torch.float64)
        if obs.numel() == 0:
            return
        low, high = obs.amin(dim=-1), obs.amax(dim=-1)
        self.low.copy_(torch.where(self.seen, torch.minimum(self.low, low), low))
        self.high.copy_(torch.where(self.seen, torch.maximum(self.high, high), high))
        self.seen.fill_(True)

    def boundaries(self) -> Tensor:
        """``[*B, k + 1]`` the region edges in state units (edge i starts region i)."""
        steps = torch.arange(self.num_clusters + 1, dtype=torch.float64) / self.num_clusters
        width = (self.high - self.low + 1.0).unsqueeze(-1)
        return self.low.unsqueeze(-1) + steps * width

    def centres(self) -> Tensor:
        edges = self.boundaries()
        return (edges[..., 1:] + edges[..., :-1]) / 2.0 - 0.5
