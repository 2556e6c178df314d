"""A grid over a box: equal cells, the same number along every dimension
(docs/continuous-envs.md).

The rules:

- N cells over a D-dimensional observation are ``n`` per dimension with ``n ** D == N``
  (:func:`grid_cells`; 16 cells over MountainCar's position and velocity are 4 x 4). Another
  N is refused, naming the nearest numbers that are a grid.
- A dimension with finite bounds is divided between them. An unbounded one (CartPole's
  velocities, ``inf`` in its Box) is divided over the range of the values seen by
  :meth:`GridAbstractor.update` so far, which grows as new values are seen (the chain walk's
  equal division does the same in one dimension); before any update it is one cell.
- A value below or above the range falls in the first or last cell of its dimension.
- Cell index: the first dimension varies slowest (row-major, like ``numpy.ravel_multi_index``):
  in a 4 x 4 grid over (position, velocity) the cell of position cell 2 and velocity cell 1 is
  ``2 * 4 + 1 = 9``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from tactile_rl.abstractors.base import Abstractor


def grid_cells(n_states: int, dims: int) -> int:
    """``n``, the cells per dimension of a grid of ``n_states`` cells over ``dims`` dimensions.

    Raises:
        ValueError: ``n_states`` is not ``n ** dims`` for an integer ``n >= 2``.
    """
    if dims < 1:
        raise ValueError(f"a grid needs at least one dimension, got {dims}")
    n = max(2, round(n_states ** (1.0 / dims)))
    if n ** dims == n_states:
        return n
    below = max(2, n - 1 if n ** dims > n_states else n)
    above = below + 1
    raise ValueError(f"a grid over a {dims}-dimensional observation has n ** {dims} cells (n "
                     f"per dimension), and {n_states} is not one: take {below ** dims} or "
                     f"{above ** dims}")


def smallest_grid(dims: int, at_least: int) -> int:
    """The fewest cells ``n ** dims`` (n >= 2) that are at least ``at_least``."""
    n = 2
    while n ** dims < at_least:
        n += 1
    return n ** dims


class GridAbstractor(Abstractor):
    """Equal cells over a box (the module docstring gives the rules).

    Args:
        num_clusters: N, the number of cells, ``n ** D``.
        low, high: ``[D]`` the box's bounds; a non-finite bound makes its dimension learned
            from the observations (both bounds then are).

    Examples:
        >>> grid = GridAbstractor(4, low=[0.0, 0.0], high=[1.0, 10.0])
        >>> grid(torch.tensor([[0.1, 1.0], [0.1, 9.0], [0.9, 1.0], [0.9, 9.0]])).tolist()
        [0, 1, 2, 3]
    """

    kind = "grid"

    low: Tensor  # [D] float64, the current lower edges
    high: Tensor  # [D] float64, the current upper edges
    learned: Tensor  # [D] bool, whether the dimension's range comes from observations
    seen: Tensor  # [] bool, whether an update has given the learned dimensions a range

    def __init__(self, num_clusters: int, low: Sequence[float], high: Sequence[float]) -> None:
        super().__init__(num_clusters)
        low_array = np.asarray(low, dtype=np.float64).reshape(-1)
        high_array = np.asarray(high, dtype=np.float64).reshape(-1)
        if low_array.shape != high_array.shape or low_array.size < 1:
            raise ValueError(f"low and high must be [D] alike, got {low_array.shape} and "
                             f"{high_array.shape}")
        self.num_features = int(low_array.size)
        self.cells = grid_cells(self.num_clusters, self.num_features)
        learned = ~(np.isfinite(low_array) & np.isfinite(high_array))
        bounded = ~learned
        if (high_array[bounded] <= low_array[bounded]).any():
            raise ValueError(f"every bounded dimension needs low < high, got low {low_array} "
                             f"and high {high_array}")
        self.register_buffer("low", torch.from_numpy(np.where(learned, 0.0, low_array)))
        self.register_buffer("high", torch.from_numpy(np.where(learned, 0.0, high_array)))
        self.register_buffer("learned", torch.from_numpy(learned))
        self.register_buffer("seen", torch.tensor(False))
        self._strides = self.cells ** np.arange(self.num_features - 1, -1, -1, dtype=np.int64)

    def _edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (self.numpy_view("low", lambda: self.low.numpy()),
                self.numpy_view("high", lambda: self.high.numpy()),
                self.numpy_view("learned", lambda: self.learned.numpy()))

    def coordinates(self, x: Tensor | np.ndarray) -> np.ndarray:
        """``[..., D]`` -> ``[..., D]`` int64, each value's cell along its dimension."""
        values = np.asarray(x, dtype=np.float64)
        if values.ndim < 1 or values.shape[-1] != self.num_features:
            raise ValueError(f"observations must have shape [..., {self.num_features}], got "
                             f"{list(values.shape)}")
        low, high, _ = self._edges()
        width = high - low
        scale = np.divide(self.cells, width, out=np.zeros_like(width), where=width > 0)
        cell = np.floor((values - low) * scale)
        return np.clip(cell, 0, self.cells - 1).astype(np.int64)

    def forward(self, x: Tensor) -> Tensor:
        """``x`` ``[..., D]`` -> ``[...]`` long, the cell index."""
        return torch.from_numpy(self.coordinates(x.detach().cpu().numpy()) @ self._strides)

    def update(self, observations: Tensor) -> None:
        """Grow the learned dimensions' ranges to the ``[N, D]`` observations' extremes."""
        values = np.asarray(observations.detach().cpu().numpy(), dtype=np.float64)
        values = values.reshape(-1, self.num_features)
        low, high, learned = self._edges()
        if values.shape[0] == 0 or not learned.any():
            return
        smallest, largest = values.min(axis=0), values.max(axis=0)
        if bool(self.seen):
            smallest, largest = np.minimum(smallest, low), np.maximum(largest, high)
        low[learned] = smallest[learned]
        high[learned] = largest[learned]
        self.seen.fill_(True)

    def centres(self) -> Tensor:
        """``[N, D]`` each cell's centre (a learned dimension's before any update: 0)."""
        low, high, _ = self._edges()
        index = np.arange(self.num_clusters)
        coordinates = np.stack(np.unravel_index(index, (self.cells,) * self.num_features), -1)
        return torch.from_numpy(low + (coordinates + 0.5) * (high - low) / self.cells)

    def get_extra_state(self) -> dict[str, Any]:
        return {**super().get_extra_state(), "num_features": self.num_features}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        super().set_extra_state(state)
        if state.get("num_features") != self.num_features:
            raise ValueError(f"this checkpoint's grid has {state.get('num_features')} "
                             f"dimensions, this one {self.num_features}")
