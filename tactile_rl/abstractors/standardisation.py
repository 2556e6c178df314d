"""Per-feature standardisation of an abstractor's inputs, from its buffer
(docs/design.md#abstractors).

k-means measures Euclidean distance, so a feature with a wide spread (a loud low-frequency
bin of a dB spectrum, say) outweighs the others. Standardising each feature to zero mean and
unit variance over the buffer of the last observations removes that, the way TorchRL's
``ObservationNorm`` / ``VecNorm`` keep running statistics: here they are the buffer's mean
and variance, recomputed whenever the buffer changes (an update), and kept in the
abstractor's buffers so ``state_dict`` saves them.
"""

from __future__ import annotations

import torch
from torch import Tensor

MIN_STD = 1e-12
"""A feature whose spread is below this is constant: it is left unscaled (std 1), not divided
by zero."""


def buffer_statistics(data: Tensor) -> tuple[Tensor, Tensor]:
    """``(mean [D], std [D])`` float64 of ``data`` ``[n, D]`` (population std; constant
    features get std 1)."""
    data = data.to(torch.float64)
    mean = data.mean(0)
    std = data.std(0, correction=0)
    return mean, torch.where(std > MIN_STD, std, torch.ones_like(std))
