"""Signal-path timings (issues 5 and 17): medians of several runs.

(s) streaming ``SpectrumTransform`` windows/s, one window per call and batches of 256 (the
    finger's [16, 125], 3 channels kept), through ``.spectrum(tensor)`` and through the
    TensorDict call; and the first fit of 20-means on 4000 x 164 features (best of 10
    seedings). First at torch's default threads with ``tactile_rl.threads.AUTO_ONE_THREAD``
    off (torch's threads on every kernel, as before issue 17), then with it on (the
    library's default: it switches torch to one thread before small work), then at 1 thread;

(a) ``SpectrumTransform`` throughput on a batch of 500 windows of [16, 125] (the finger at
    380 Hz, 0.33 s), windows per second: with all 16 channels kept and with the paper's 3;
    and, for the filter stage alone, the torch block filter against ``scipy.signal.sosfilt``
    with carried ``zi`` (the alternative that was measured before choosing);
(b) one k-means retrain on 500 observations of 3 x 63 features, k = 5: an episode's update
    (20 new observations into the full buffer, then warm-started Lloyd), and the first fit
    (best of 10 greedy k-means++ seedings);
(c) one autoencoder update (the same data and update).

Run: ``python benchmarks/signal_pipeline.py [--threads N] [--streaming-only] [--json PATH |
--no-json]`` (the figures also go to ``benchmarks/results/signal_pipeline.json``); without
``--threads`` it measures with torch's default intra-op threads and then with one. On a busy
machine two threads can be far slower than one (they wait for each other); each block says
which was used and the load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import numpy as np
import scipy.signal
import torch
from record import BenchmarkRecord, add_json_options
from tensordict import TensorDict

import tactile_rl.threads
from tactile_rl.abstractors import AutoencoderAbstractor, KMeansAbstractor
from tactile_rl.trainers.cli import quiet_libraries
from tactile_rl.transforms import SpectrumConfig, SpectrumTransform

BATCH, CHANNELS, T = 500, 16, 125
FEATURES, K = 3 * 63, 5


def median_ms(fn: Callable[[], object], repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def bench_transform(channels: tuple[int, ...] | None, repeats: int) -> float:
    """Windows per second through ``SpectrumTransform.spectrum`` (the stream advancing)."""
    generator = torch.Generator().manual_seed(0)
    windows = torch.randn(BATCH, CHANNELS, T, generator=generator) + 100.0
    transform = SpectrumTransform(SpectrumConfig(channels=channels))
    ms = median_ms(lambda: transform.spectrum(windows), repeats)
    return BATCH / (ms / 1e3)


def bench_streaming(batch: int, tensordict: bool, calls: int) -> float:
    """Windows per second, ``calls`` consecutive windows of ``[batch, 16, 125]`` (batch 0: a
    single ``[16, 125]`` window per call), 3 channels kept."""
    generator = torch.Generator().manual_seed(0)
    shape = (CHANNELS, T) if batch == 0 else (batch, CHANNELS, T)
    windows = [torch.randn(*shape, generator=generator) + 100.0 for _ in range(8)]
    transform = SpectrumTransform(channels=(0, 5, 10))
    if tensordict:
        inputs = [TensorDict(mems=w, batch_size=w.shape[:-2]) for w in windows]

        def step(i: int) -> object:
            return transform(inputs[i % 8])
    else:
        def step(i: int) -> object:
            return transform.spectrum(windows[i % 8])
    for i in range(5):
        step(i)
    start = time.perf_counter()
    for i in range(calls):
        step(i)
    return max(batch, 1) * calls / (time.perf_counter() - start)


def bench_first_fit_20_means(repeats: int = 3) -> float:
    """ms of the first fit (best of 10 seedings) of 20-means on 4000 x 164 features."""
    generator = torch.Generator().manual_seed(2)
    centres = 0.5 * torch.randn(20, 164, generator=generator, dtype=torch.float64)
    x = centres[torch.randint(20, (4000,), generator=generator)] + torch.randn(
        4000, 164, generator=generator, dtype=torch.float64)
    times = []
    for _ in range(repeats):
        abstractor = KMeansAbstractor(20, 164, buffer_size=4000, seed=0)
        start = time.perf_counter()
        abstractor.update(x)
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def run_streaming(auto: bool, record: BenchmarkRecord) -> None:
    """Block (s) at the current thread setting, with ``AUTO_ONE_THREAD`` as given."""
    saved = tactile_rl.threads.AUTO_ONE_THREAD
    tactile_rl.threads.AUTO_ONE_THREAD = auto
    try:
        label = ("AUTO_ONE_THREAD on (the library's default)" if auto
                 else "AUTO_ONE_THREAD off (torch's threads)")
        block = f"(s) threads {torch.get_num_threads()} at the start, {label}"
        print(f"threads {torch.get_num_threads()} at the start, {label}:")
        for batch, calls in ((0, 400), (256, 20)):
            rates = [bench_streaming(batch, td, calls) for td in (False, True)]
            what = "single windows" if batch == 0 else f"batches of {batch}"
            print(f"  streaming {what}: {rates[0]:,.0f} windows/s with .spectrum(tensor), "
                  f"{rates[1]:,.0f} through the TensorDict call")
            record.add(f"{block}: streaming {what}, .spectrum(tensor)", rates[0], "windows/s")
            record.add(f"{block}: streaming {what}, TensorDict call", rates[1], "windows/s")
        first_fit = bench_first_fit_20_means()
        print(f"  first fit of 20-means on 4000 x 164: {first_fit:,.0f} ms")
        record.add(f"{block}: first fit of 20-means on 4000 x 164", first_fit, "ms")
        print(f"  (threads now {torch.get_num_threads()})")
    finally:
        tactile_rl.threads.AUTO_ONE_THREAD = saved


def bench_filter_only(repeats: int) -> tuple[float, float]:
    """Windows per second of the IIR stage on all 16 channels: torch block vs scipy sosfilt."""
    generator = torch.Generator().manual_seed(0)
    windows = torch.randn(BATCH, CHANNELS, T, generator=generator, dtype=torch.float64)
    transform = SpectrumTransform()
    iir = transform.iir
    state = torch.zeros(BATCH, CHANNELS, iir.num_states, dtype=torch.float64)
    torch_ms = median_ms(lambda: iir(windows, state), repeats)
    sos = iir.sos
    zi = np.zeros((sos.shape[0], BATCH, CHANNELS, 2))
    x = windows.numpy()
    scipy_ms = median_ms(lambda: scipy.signal.sosfilt(sos, x, axis=-1, zi=zi), repeats)
    return BATCH / (torch_ms / 1e3), BATCH / (scipy_ms / 1e3)


def drifting_clusters(n: int, step: int, generator: torch.Generator,
                      centres: torch.Tensor) -> torch.Tensor:
    """``[n, FEATURES]`` observations of 5 clusters whose centres drift with ``step``."""
    drift = 0.02 * step * torch.ones(FEATURES, dtype=torch.float64)
    truth = torch.randint(K, (n,), generator=generator)
    noise = torch.randn(n, FEATURES, generator=generator, dtype=torch.float64)
    return (centres[truth] + drift + noise).to(torch.float32)


def bench_abstractor(make: Callable[[], KMeansAbstractor | AutoencoderAbstractor],
                     repeats: int) -> tuple[float, float]:
    """``(first fit ms, median episode update ms)`` on a full buffer of 500."""
    generator = torch.Generator().manual_seed(1)
    centres = 0.5 * torch.randn(K, FEATURES, generator=generator, dtype=torch.float64)
    first = drifting_clusters(500, 0, generator, centres)
    firsts = []
    for _ in range(3):
        abstractor = make()
        start = time.perf_counter()
        abstractor.update(first)
        firsts.append((time.perf_counter() - start) * 1e3)
    episodes = [drifting_clusters(20, step, generator, centres) for step in range(repeats + 2)]
    step = iter(episodes)
    ms = median_ms(lambda: abstractor.update(next(step)), repeats)
    return statistics.median(firsts), ms


def run(repeats: int, record: BenchmarkRecord) -> None:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"threads {torch.get_num_threads()}  (cpus {os.cpu_count()}, load average {load:.2f})")
    block = f"threads {torch.get_num_threads()}"
    all_16 = bench_transform(None, repeats)
    paper_3 = bench_transform((0, 5, 10), repeats)
    print(f"  spectrum transform, 500 windows [16, 125], all 16 channels: {all_16:,.0f} windows/s")
    print(f"  spectrum transform, 500 windows [16, 125], 3 channels kept: {paper_3:,.0f} windows/s")
    record.add(f"(a) {block}: spectrum transform, 500 windows, all 16 channels", all_16,
               "windows/s")
    record.add(f"(a) {block}: spectrum transform, 500 windows, 3 channels kept", paper_3,
               "windows/s")
    torch_rate, scipy_rate = bench_filter_only(repeats)
    print(f"  IIR stage only, 16 channels: torch block {torch_rate:,.0f} windows/s, "
          f"scipy sosfilt {scipy_rate:,.0f} windows/s")
    record.add(f"(a) {block}: IIR stage only, 16 channels, torch block", torch_rate, "windows/s")
    record.add(f"(a) {block}: IIR stage only, 16 channels, scipy sosfilt", scipy_rate,
               "windows/s")
    kmeans_first, kmeans_update = bench_abstractor(
        lambda: KMeansAbstractor(K, FEATURES, seed=0), repeats)
    print(f"  k-means retrain (500 x 189, k=5, episode update): {kmeans_update:.2f} ms "
          f"(first fit, best of 10 seedings: {kmeans_first:.1f} ms)")
    record.add(f"(b) {block}: k-means retrain, episode update", kmeans_update, "ms")
    record.add(f"(b) {block}: k-means first fit, best of 10 seedings", kmeans_first, "ms")
    ae_first, ae_update = bench_abstractor(
        lambda: AutoencoderAbstractor(K, FEATURES, seed=0), max(5, repeats // 2))
    print(f"  autoencoder update (500 x 189, k=5, 5 epochs): {ae_update:.1f} ms "
          f"(first update, 20 epochs: {ae_first:.1f} ms)")
    record.add(f"(c) {block}: autoencoder update, 5 epochs", ae_update, "ms")
    record.add(f"(c) {block}: autoencoder first update, 20 epochs", ae_first, "ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=None,
                        help="torch intra-op threads (default: torch's choice, then 1)")
    parser.add_argument("--repeats", type=int, default=21)
    parser.add_argument("--streaming-only", action="store_true",
                        help="only block (s): streaming windows/s and the 20-means first fit")
    add_json_options(parser)
    args = parser.parse_args()
    record = BenchmarkRecord("signal_pipeline", args)
    quiet_libraries()  # TorchRL's INFO lines off stdout, as the command line does
    settings = [args.threads] if args.threads is not None else [torch.get_num_threads(), 1]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"cpus {os.cpu_count()}, load average {load:.2f}")
    # The library's switch to one thread is one-way, so at default threads the block with
    # AUTO_ONE_THREAD off comes first. (Setting 2 threads again is safe here only because no
    # batched 400 x 400 float64 solve follows: tactile_rl.threads.)
    for threads in dict.fromkeys(settings):  # in order, without repeats
        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
        if threads > 1:
            run_streaming(auto=False, record=record)
        run_streaming(auto=True, record=record)
    if args.streaming_only:
        record.write()
        return
    for threads in dict.fromkeys(settings):
        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
        tactile_rl.threads.AUTO_ONE_THREAD = False
        run(args.repeats, record)
    record.write()


if __name__ == "__main__":
    main()
