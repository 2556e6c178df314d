"""Abstractors: group sensory inputs into abstractor states y_j (docs/design.md#abstractors)."""

from __future__ import annotations

from typing import Any

from tactile_rl.abstractors.autoencoder import AutoencoderAbstractor, AutoencoderConfig
from tactile_rl.abstractors.base import Abstractor, checkpoint_kind
from tactile_rl.abstractors.equal_division import EqualDivision
from tactile_rl.abstractors.grid import GridAbstractor
from tactile_rl.abstractors.kmeans import KMeansAbstractor
from tactile_rl.abstractors.observation_buffer import ObservationBuffer
from tactile_rl.abstractors.per_agent import PerAgentAbstractor

ABSTRACTORS: dict[str, type[Abstractor]] = {
    cls.kind: cls for cls in (EqualDivision, KMeansAbstractor, AutoencoderAbstractor,
                              GridAbstractor)
}
"""The implementations by their config value (``abstractor = "equal-division" | "kmeans" |
"autoencoder" | "grid"``)."""


def make_abstractor(kind: str, num_clusters: int, **kwargs: Any) -> Abstractor:
    """Build the abstractor named by ``kind`` (a config value).

    ``kwargs`` go to the implementation: ``batch_shape`` for ``equal-division``;
    ``num_features`` (required), ``buffer_size``, ``seed`` and ``standardize`` for ``kmeans``
    and ``autoencoder``; ``low`` and ``high`` (required) for ``grid``.
    """
    if kind not in ABSTRACTORS:
        raise ValueError(f"abstractor must be one of {', '.join(ABSTRACTORS)}; got {kind!r}")
    if kind in ("kmeans", "autoencoder") and "num_features" not in kwargs:
        raise ValueError(f"make_abstractor({kind!r}, {num_clusters!r}) needs num_features=D, the "
                         f"length of one observation (e.g. SpectrumTransform.num_features)")
    if kind == "grid" and not {"low", "high"} <= kwargs.keys():
        raise ValueError(f"make_abstractor('grid', {num_clusters!r}) needs low=[D] and high=[D], "
                         f"the box's bounds")
    return ABSTRACTORS[kind](num_clusters, **kwargs)


__all__ = [
    "ABSTRACTORS",
    "Abstractor",
    "AutoencoderAbstractor",
    "AutoencoderConfig",
    "EqualDivision",
    "GridAbstractor",
    "KMeansAbstractor",
    "ObservationBuffer",
    "PerAgentAbstractor",
    "checkpoint_kind",
    "make_abstractor",
]
