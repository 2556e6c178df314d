"""TorchRL transforms of the tactile signal path (paper section 3.2.1,
docs/design.md#signal-pipeline).

Its names are imported when first used (:mod:`tactile_rl.lazy`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from tactile_rl.lazy import lazy_imports

if TYPE_CHECKING:
    from tactile_rl.transforms.channel_selection import channel_quality_db, select_channels
    from tactile_rl.transforms.iir import BlockSosFilter, design_filter_sos
    from tactile_rl.transforms.spectrum import SpectrumConfig, SpectrumTransform

__getattr__, __dir__ = lazy_imports(__name__, __file__)

__all__ = [
    "BlockSosFilter",
    "SpectrumConfig",
    "SpectrumTransform",
    "channel_quality_db",
    "design_filter_sos",
    "select_channels",
]
