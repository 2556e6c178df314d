"""TorchRL transforms of the tactile signal path (paper section 3.2.1,
docs/design.md#signal-pipeline)."""

from __future__ import annotations

from tactile_rl.transforms.channel_selection import channel_quality_db, select_channels
from tactile_rl.transforms.iir import BlockSosFilter, design_filter_sos
from tactile_rl.transforms.spectrum import SpectrumConfig, SpectrumTransform

__all__ = [
    "BlockSosFilter",
    "SpectrumConfig",
    "SpectrumTransform",
    "channel_quality_db",
    "design_filter_sos",
    "select_channels",
]
