"""Small tensor work on one thread: torch's intra-op threads cost more than they give there.

On this project's tensors (one window is 16 x 125 samples, a k-means buffer 500 x 189) torch's
default of one intra-op thread per core made the work slower, not faster: the threads wait
for each other and for the machine's other processes on every small kernel. Measured on 2
cores (``benchmarks/signal_pipeline.py``; docs/design.md#threads): one-window
streaming about 10x and batches of 256 windows about 6x slower at 2 threads than at 1.

So the first time the library does such work at more than one thread
(:func:`one_thread_for_small_work`), it sets torch to one intra-op thread for the rest of
the process, as the project's own commands do from their start (docs/design.md#threads), and logs
it. It does not set the old count back afterwards, on purpose: with torch 2.13.0's CPU wheel any
``torch.set_num_threads(2)`` call makes a later batched float64 solve of 400 x 400 systems
fail in oneMKL ("Parameter 6 was incorrect on entry to DLASWP") and hang (measured;
docs/design.md#onemkl-fault), so a scoped switch that restores two threads would plant that fault in
the user's process. Set ``AUTO_ONE_THREAD = False`` to keep torch's setting untouched.
"""

from __future__ import annotations

import logging

import torch

SMALL_WORK_ELEMENTS = 1 << 22
"""Inputs of at most this many elements count as small (a batch of 2,000 windows of
16 x 125; measured: at 2 threads a batch of 256 windows was still 6x slower than at 1)."""
AUTO_ONE_THREAD = True
"""Whether :func:`one_thread_for_small_work` may set torch to one thread."""

_log = logging.getLogger(__name__)


def one_thread_for_small_work(num_elements: int) -> None:
    """Before small work (``num_elements`` <= ``SMALL_WORK_ELEMENTS``): if torch runs more
    than one intra-op thread and ``AUTO_ONE_THREAD`` is set, set it to one (logged once).

    Args:
        num_elements: The size of the work's main input (``tensor.numel()``).
    """
    if not AUTO_ONE_THREAD or num_elements > SMALL_WORK_ELEMENTS:
        return
    threads = torch.get_num_threads()
    if threads > 1:
        torch.set_num_threads(1)
        _log.info("torch intra-op threads set from %d to 1: small tensor work is faster on "
                  "one (tactile_rl.threads; AUTO_ONE_THREAD = False keeps them)", threads)
