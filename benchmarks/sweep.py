"""The same 20-run chain-walk sweep on the local pool and on a local Ray instance.

``tactile-rl sweep --grid inskills=4 --grid episodes=E --seeds 0-19``, once with
``--workers 2`` (two worker processes of one torch thread, forked on Linux) and once with
``--ray`` on ``ray.init(num_cpus=2)``, each into its own temporary sweep folder, in the order
pool, Ray, pool (the machine's load drifts; the overhead is against the mean of the two pool
runs). Each wall time runs from the start of the sweep to its table, so the pool's start and
the Ray workers' imports are in it, and Ray's ``ray.init`` is added (and shown alone); this
process has imported the command before the first. It prints Ray's overhead over the pool
and whether the sweeps wrote the same run folders (the locks' PIDs aside).

Run: ``python benchmarks/sweep.py [--episodes 30] [--seeds 0-19] [--json PATH | --no-json]``
(nice it on a shared machine; the target is an overhead of at most 15% on 2 cores). The
figures also go to ``benchmarks/results/sweep.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

from record import BenchmarkRecord, add_json_options

from tactile_rl.trainers.cli import build_parser, quiet_libraries


def sweep(folder: Path, episodes: int, seeds: str, executor: list[str]) -> float:
    """Run the sweep into ``folder`` (its printing kept aside); its wall time in seconds."""
    from tactile_rl.trainers.sweep import run

    argv = ["sweep", "--grid", "inskills=4", "--grid", f"episodes={episodes}",
            "--seeds", seeds, "--sweep-dir", str(folder), *executor]
    args = build_parser().parse_args(argv)
    start = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        code = run(args)
    seconds = time.perf_counter() - start
    if code != 0:
        raise SystemExit(f"the sweep in {folder} failed (see {folder / 'summary.json'})")
    return seconds


def run_files(folder: Path) -> dict[str, bytes]:
    runs = folder / "runs"
    return {str(p.relative_to(runs)): p.read_bytes() for p in sorted(runs.rglob("*"))
            if p.is_file() and p.name != ".lock"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=30, help="episodes per run")
    parser.add_argument("--seeds", default="0-19", help="the sweep's seeds (20 runs)")
    add_json_options(parser)
    args = parser.parse_args()
    record = BenchmarkRecord("sweep", args)
    quiet_libraries()
    try:
        import ray
    except ImportError:
        raise SystemExit("benchmarks/sweep.py needs Ray: pip install 'tactile-rl[ray]'") from None
    import tactile_rl.trainers.explore  # noqa: F401  (the driver's imports, before any timing)

    with tempfile.TemporaryDirectory(prefix="sweep-bench-") as tmp:
        first = sweep(Path(tmp) / "local", args.episodes, args.seeds, ["--workers", "2"])
        print(f"local pool (2 processes): {first:.1f} s", flush=True)
        start = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
                 configure_logging=False)
        init = time.perf_counter() - start
        try:
            on_ray = init + sweep(Path(tmp) / "ray", args.episodes, args.seeds, ["--ray"])
        finally:
            ray.shutdown()
        print(f"local Ray (num_cpus=2): {on_ray:.1f} s, of which ray.init {init:.1f} s",
              flush=True)
        second = sweep(Path(tmp) / "local2", args.episodes, args.seeds, ["--workers", "2"])
        print(f"local pool again: {second:.1f} s", flush=True)
        local = (first + second) / 2
        same = (run_files(Path(tmp) / "local") == run_files(Path(tmp) / "ray")
                == run_files(Path(tmp) / "local2"))
        runs = len(list((Path(tmp) / "local" / "runs").iterdir()))
    overhead, without_init = 100 * (on_ray / local - 1), 100 * ((on_ray - init) / local - 1)
    print(f"{runs} runs of {args.episodes} chain-walk episodes: Ray's overhead "
          f"{overhead:+.1f}% over the pool ({without_init:+.1f}% without ray.init); the run "
          f"folders are {'identical' if same else 'DIFFERENT'}")
    record.add("local pool (2 processes), first run", first, "s")
    record.add("local Ray (num_cpus=2), ray.init included", on_ray, "s")
    record.add("of it ray.init", init, "s")
    record.add("local pool, second run", second, "s")
    record.add("Ray's overhead over the pool", overhead, "%", ("<=", 15))
    record.add("Ray's overhead over the pool without ray.init", without_init, "%")
    record.add("run folders", runs, "runs",
               note="identical on the three executors" if same else "DIFFERENT")
    record.write()


if __name__ == "__main__":
    main()
