"""The common abstractor interface (paper section 2.1.1, docs/design.md#abstractors).

An abstractor groups sensory inputs into ``num_clusters`` abstractor states y_j, one per
inSkill. It is an ``nn.Module`` whose learned state lives in buffers, so ``state_dict`` saves
it; ``kind`` names the implementation in checkpoints, and loading one kind's state into
another is an error.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

from tensordict.nn import TensorDictModule
from torch import Tensor

from tactile_rl.numpy_views import BufferViews


class Abstractor(BufferViews, ABC):
    """Maps observations to cluster indices and adapts at every episode end.

    Subclasses set ``kind`` and implement :meth:`forward`, :meth:`update` and
    :meth:`centres`. The contract every implementation keeps:

    - ``forward(x)`` returns long cluster indices in ``[0, num_clusters)``, one per
      observation (``x`` is ``[...]`` of scalar readings for ``equal-division``, ``[..., D]``
      of feature vectors for ``kmeans`` and ``autoencoder``); it changes no state.
    - ``update(observations)`` takes one episode's observations and adapts.
    - Everything that ``forward`` and later updates depend on, random-generator state
      included, is in ``state_dict()``: a fresh instance built with the same arguments that
      loads it gives the same outputs and the same future updates. The extra state records
      ``kind``, so loading another kind's checkpoint raises a ``ValueError`` that says which
      kind it holds. A subclass that adds extra state extends ``get_extra_state`` /
      ``set_extra_state`` and calls ``super()`` first.
    """

    kind: ClassVar[str]
    """The config value that selects this implementation (``abstractor = ...``)."""

    def __init__(self, num_clusters: int) -> None:
        super().__init__()
        if int(num_clusters) != num_clusters or num_clusters < 1:
            raise ValueError(f"num_clusters must be an integer >= 1, got {num_clusters!r}")
        self.num_clusters = int(num_clusters)

    @abstractmethod
    def forward(self, x: Tensor) -> Tensor:
        """The cluster index (long) of each observation in ``x``."""

    @abstractmethod
    def update(self, observations: Tensor) -> None:
        """Adapt to an episode's observations (called once per episode end)."""

    @property
    def fitted(self) -> bool:
        """Whether the abstractor has learned its clusters (an update has seen >= k rows)."""
        return True

    def predict(self, x: Tensor) -> Tensor:
        """``forward``, but refusing before the first fit (offline use: there is no "cluster 0
        until trained" convention to rely on, and all-zero labels would look like a result).

        Raises:
            RuntimeError: if no update has seen ``num_clusters`` observations yet.
        """
        if not self.fitted:
            raise RuntimeError(
                f"the {self.kind} abstractor has not been fitted: update() it with at least "
                f"{self.num_clusters} observations first (forward() labels everything cluster 0 "
                f"until then, which is what the agent's first episode needs)")
        return self(x)

    @abstractmethod
    def centres(self) -> Tensor:
        """A description of each cluster for plots: its centre, or the region's bounds."""

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The agent dimensions of the learned state: ``()`` for one agent's abstractor."""
        return ()

    def get_extra_state(self) -> dict[str, Any]:
        return {"kind": self.kind, "num_clusters": self.num_clusters}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        kind = state.get("kind")
        if kind != self.kind:
            raise ValueError(
                f"this checkpoint holds a {kind!r} abstractor, not {self.kind!r}: "
                f"set abstractor = {kind!r} to load it")
        if state.get("num_clusters") != self.num_clusters:
            raise ValueError(
                f"this checkpoint's abstractor has {state.get('num_clusters')} clusters, "
                f"this one {self.num_clusters}")

    def as_module(self, in_key: str, out_key: str = "cluster") -> TensorDictModule:
        """This abstractor as a ``TensorDictModule`` reading ``in_key``, writing ``out_key``."""
        return TensorDictModule(self, in_keys=[in_key], out_keys=[out_key])


def checkpoint_kind(state_dict: Mapping[str, Any], prefix: str = "") -> str:
    """The ``kind`` recorded in an abstractor's ``state_dict`` (under ``prefix``).

    Lets a loader build the matching implementation before ``load_state_dict``.
    """
    extra = state_dict.get(prefix + "_extra_state")
    if not isinstance(extra, Mapping) or "kind" not in extra:
        raise ValueError(f"no abstractor state under {prefix + '_extra_state'!r}: is this an "
                         f"abstractor's state_dict (and is the prefix right)?")
    return str(extra["kind"])
