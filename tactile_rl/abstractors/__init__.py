"""Abstractors: group sensory inputs into abstractor states y_j (DESIGN 2.5)."""

from __future__ import annotations

from typing import Any

from tactile_rl.abstractors.base import Abstractor
from tactile_rl.abstractors.equal_division import EqualDivision

ABSTRACTORS: dict[str, type[Abstractor]] = {EqualDivision.kind: EqualDivision}
"""The implementations by their config value."""


def make_abstractor(kind: str, num_clusters: int, **kwargs: Any) -> Abstractor:
    """Build the abstractor named by ``kind`` (a config value)."""
    if kind not in ABSTRACTORS:
        raise ValueError(f"abstractor must be one of {', '.join(ABSTRACTORS)}; got {kind!r}")
    return ABSTRACTORS[kind](num_clusters, **kwargs)


__all__ = ["ABSTRACTORS", "Abstractor", "EqualDivision", "make_abstractor"]
