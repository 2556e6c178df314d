"""Small tensor work on one thread: torch's intra-op threads cost more than they give there.

On this project's tensors (one window is 16 x 125 samples, a k-means buffer 500 x 189) torch's
default of one intra-op thread per core made the work slower, not faster: the threads wait
for each other and for the machine's other processes on every small kernel. Measured on 2
cores (``benchmarks/signal_pipeline.py``): one-window streaming and the first 20-means fit
each several times slower at 2 threads than at 1 (the numbers: README, "Signal pipeline
speed"). :func:`small_work_threads` runs a block at one thread when its input is small and
restores the caller's setting afterwards, so the library is fast at torch's default settings
and a user's own choice of threads is kept for large work.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch

SMALL_WORK_ELEMENTS = 1 << 20
"""Inputs of at most this many elements run at one thread (about a batch of 500 windows of
16 x 125; measured: at 2 threads a batch of 256 windows was no faster than at 1)."""


@contextmanager
def small_work_threads(num_elements: int) -> Iterator[None]:
    """Run the block at one intra-op thread if ``num_elements`` is small; restore after.

    Args:
        num_elements: The size of the block's main input (``tensor.numel()``).
    """
    threads = torch.get_num_threads()
    if threads == 1 or num_elements > SMALL_WORK_ELEMENTS:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
