"""Scaling with the world's size (issue 24): memory and time against what the agent has seen.

Open n x n grids written here (4 actions; the intended move with probability 2/3, each other
direction with 1/9; a move into the border stays), 100-step episodes from the centre, k = 4
inSkills on an equal division of the state index. Each size runs in its own process, so that
its peak RSS is its own; the interpreter with torch, NumPy and numba imported is measured the
same way and subtracted. Per size: peak RSS above that interpreter, the checkpoint's size
(the agent's ``state_dict`` saved as a run saves ``last.pt``), the model's own arrays, ms per
episode (after the first 10) and the between-episode update (``CuriousAgent.end_episode``, median),
and the supported entries. The plot of time against entries goes next to the JSON.

``--solver`` times the module solve's two evaluations on the same grid models (the exact LU
solve and warm-started Gauss-Seidel, :mod:`tactile_rl.kernels.module_solver`) and their Q's
largest difference: the crossover ``DIRECT_STATES`` is read from it.

``--taxi`` times Taxi-v4 (500 states, 6 actions, 25-step episodes, gymnasium through TorchRL)
on this tree and on ``--base-rev`` (its files from ``git archive`` in a cache folder, as
``benchmarks/agent.py`` extracts its baseline; run with PYTHONPATH), three times each,
alternating, by the wall clock and by the process's CPU time.

Run: ``python benchmarks/scaling.py [--sizes 64 256 1024 4096] [--large] [--episodes 60]
[--solver] [--taxi] [--base-rev REV] [--json PATH | --no-json]`` (figures also go to
``benchmarks/results/scaling.json``; the plot to ``benchmarks/results/scaling.png``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from agent import baseline_tree
from record import RESULTS, BenchmarkRecord, add_json_options

ROOT = Path(__file__).resolve().parent.parent
SIZES = (64, 256, 1024, 4096)
LARGE = 16_384
INTENDED = 2 / 3
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))  # up, down, left, right
BASE_REV = "dc86833"


def grid_tables(states: int):  # -> WorldTables
    """The open n x n grid (n^2 = ``states``) as the engine's tables."""
    import numpy as np

    from tactile_rl.agent.tabular_world import WorldTables

    n = round(states**0.5)
    if n * n != states:
        raise SystemExit(f"--sizes: {states} is not a square number of states")
    next_state = np.empty((states, 4, 4), dtype=np.int64)
    for s in range(states):
        row, col = divmod(s, n)
        for a in range(4):
            outcomes = [a, *(other for other in range(4) if other != a)]
            for j, move in enumerate(outcomes):
                r, c = row + MOVES[move][0], col + MOVES[move][1]
                next_state[s, a, j] = r * n + c if 0 <= r < n and 0 <= c < n else s
    cumulative = np.cumsum([INTENDED, *[(1 - INTENDED) / 3] * 3])
    cumulative[-1] = 1.0
    return WorldTables(next_state=next_state,
                       cumulative=np.broadcast_to(cumulative, (states, 4, 4)).copy(),
                       reward=np.zeros(states), noise=0.0, start_state=(n // 2) * n + n // 2)


def grid_agent(states: int, seed: int = 0):
    from tactile_rl.abstractors import EqualDivision
    from tactile_rl.agent import AgentConfig, CuriousAgent
    from tactile_rl.agent.tabular_world import TabularWorld

    agent = CuriousAgent(states, 4, AgentConfig(k=4, tau_e=100), EqualDivision(4), seeds=seed,
                         learn_key="state")
    return agent, TabularWorld(grid_tables(states), seeds=[seed + 1_000_003])


def peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def one_grid(states: int, episodes: int) -> dict[str, float]:
    """One size, in this process (``--one-grid``)."""
    from tactile_rl.trainers.checkpoint import save_checkpoint

    agent, world = grid_agent(states)
    updates: list[float] = []
    end_episode = agent.end_episode

    def timed_end(record):  # the between-episode update, as the agent runs it
        start = time.perf_counter()
        result = end_episode(record)
        updates.append(time.perf_counter() - start)
        return result

    agent.end_episode = timed_end
    times = []
    for _ in range(episodes):
        start = time.perf_counter()
        agent.run_episode(world)
        times.append(time.perf_counter() - start)
    model = agent.model
    model_bytes = model.successor.nbytes + model.values.nbytes + sum(a.nbytes for a in model.rows)
    out = {"states": states, "episodes": episodes,
           "ms_per_episode": 1000 * statistics.mean(times[10:]),
           "update_ms": 1000 * statistics.median(updates[10:]),
           "entries": int(model.entries().sum()),
           "model_mb": model_bytes / 1e6}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "last.pt"
        save_checkpoint(path, {"agent": agent.state_dict(), "episode": episodes})
        out["checkpoint_mb"] = path.stat().st_size / 1e6
    out["peak_rss_mb"] = peak_rss_mb()
    return out


def interpreter_rss_mb() -> float:
    """Peak RSS of a process that imports what the benchmark's processes import."""
    code = ("import torch, numpy, numba, resource; import tactile_rl.agent.agent; "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)")
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                          text=True)
    return float(done.stdout.strip().splitlines()[-1])


def run_grid(states: int, episodes: int) -> dict[str, float]:
    done = subprocess.run([sys.executable, __file__, "--one-grid", str(states), "--episodes",
                           str(episodes)],
                          check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def solver_crossover(states: int, episodes: int, repeats: int = 5) -> dict[str, float]:
    """ms of the agent's last between-episode solve on the grid after ``episodes`` episodes,
    by each evaluation, warm-started as the agent starts it (the previous solve's policy and
    V, on the model updated since), and cold (no start); the largest |Q difference|."""
    import numpy as np

    from tactile_rl.agent.solve import solve_modules

    agent, world = grid_agent(states)
    for _ in range(episodes - 1):
        agent.run_episode(world)
    start, previous = agent.policy.numpy().copy(), agent.q.numpy().copy()
    agent.run_episode(world)
    progress = agent.progress.numpy()
    out: dict[str, float] = {"states": states, "entries": int(agent.model.entries().sum())}
    q = {}
    for name, limit in (("direct", 10**9), ("sweeps", 0)):
        for warm in (True, False):
            def solve(limit=limit, warm=warm):
                return solve_modules(agent.model, agent.layout, agent.config, progress,
                                     start_policy=start if warm else None,
                                     problems=agent.problems,
                                     start_q=previous if warm else None,
                                     direct_states=limit)
            q[name, warm] = solve().q.numpy()
            runs = []
            for _ in range(repeats):
                begin = time.perf_counter()
                solve()
                runs.append(time.perf_counter() - begin)
            out[f"{name}_{'warm' if warm else 'cold'}_ms"] = 1000 * statistics.median(runs)
    out["largest_q_difference"] = float(max(np.abs(q["direct", w] - q["sweeps", w]).max()
                                            for w in (True, False)))
    return out


TAXI_SCRIPT = """
import json, statistics, sys, time
import torch
from torchrl.envs import GymEnv
from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.agent.torchrl_world import TorchRLWorld
torch.set_num_threads(1)
env = GymEnv("Taxi-v4")
env.set_seed(0)
world = TorchRLWorld(env)
agent = CuriousAgent(500, 6, AgentConfig(k=4, tau_e=25), EqualDivision(4), seeds=0,
                     sensor_key="state", learn_key="state")
times, cpu = [], []
for _ in range(int(sys.argv[1])):
    start, start_cpu = time.perf_counter(), time.process_time()
    agent.run_episode(world)
    times.append(time.perf_counter() - start)
    cpu.append(time.process_time() - start_cpu)
print(json.dumps({"ms_per_episode": 1000 * statistics.mean(times[10:]),
                  "cpu_ms_per_episode": 1000 * statistics.mean(cpu[10:])}))
"""


def taxi_ms(tree: Path, episodes: int) -> dict[str, float]:
    """Taxi-v4's ms per episode on ``tree`` by the wall clock (``ms_per_episode``) and by the
    process's CPU time (``cpu_ms_per_episode``, which a loaded machine inflates less)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, "-c", TAXI_SCRIPT, str(episodes)], cwd=tree, env=env,
                          check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def plot(rows: list[dict[str, float]], path: Path) -> None:
    """Time against the stored entries (left) and against the states (right): what does not
    follow the entries is the O(S A) work per episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(9, 3.5), sharey=True)
    for axis, key, label in ((axes[0], "entries", "stored model entries (s, a, s')"),
                             (axes[1], "states", "states")):
        x = [row[key] for row in rows]
        axis.loglog(x, [row["ms_per_episode"] for row in rows], "o-", label="episode")
        axis.loglog(x, [row["update_ms"] for row in rows], "s--",
                    label="between-episode update")
        for row in rows:
            axis.annotate(f"{row['states']:,}", (row[key], row["ms_per_episode"]), fontsize=7,
                          xytext=(4, 4), textcoords="offset points")
        axis.set_xlabel(label)
    axes[0].set_ylabel("ms")
    axes[0].legend(fontsize=8)
    figure.suptitle("open grids, k = 4, 100-step episodes (labels: states)", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    parser.add_argument("--large", action="store_true", help=f"also {LARGE:,} states")
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--solver", action="store_true", help="time the two evaluations")
    parser.add_argument("--solver-sizes", type=int, nargs="+",
                        default=[36, 64, 121, 256, 529, 1024, 4096])
    parser.add_argument("--taxi", action="store_true", help="Taxi-v4 against --base-rev")
    parser.add_argument("--taxi-episodes", type=int, default=60)
    parser.add_argument("--base-rev", default=BASE_REV)
    parser.add_argument("--one-grid", type=int, default=None, help=argparse.SUPPRESS)
    add_json_options(parser)
    args = parser.parse_args()
    if args.one_grid is not None:
        print(json.dumps(one_grid(args.one_grid, args.episodes)))
        return
    record = BenchmarkRecord("scaling", args)
    base_mb = interpreter_rss_mb()
    print(f"interpreter with torch, NumPy, numba and the agent imported: {base_mb:.0f} MB",
          flush=True)
    record.add("interpreter RSS", base_mb, "MB")
    sizes = [*args.sizes, *([LARGE] if args.large else [])]
    rows = []
    print("| states | peak RSS above it | last.pt | model arrays | ms per episode | update | "
          "entries |")
    print("|---|---|---|---|---|---|---|")
    for states in sizes:
        row = run_grid(states, args.episodes)
        rows.append(row)
        above = row["peak_rss_mb"] - base_mb
        checkpoint = f"{row['checkpoint_mb']:.2f} MB"
        print(f"| {states:,} | {above:.0f} MB | {checkpoint} | {row['model_mb']:.2f} MB | "
              f"{row['ms_per_episode']:.2f} | {row['update_ms']:.2f} ms | {row['entries']:,} |",
              flush=True)
        rss_target = ("<=", 1024.0) if states == 4096 else None
        record.add(f"{states} states: peak RSS above the interpreter", above, "MB", rss_target)
        record.add(f"{states} states: last.pt", row["checkpoint_mb"], "MB",
                   ("<=", 10.0) if states == 4096 else None)
        record.add(f"{states} states: model arrays", row["model_mb"], "MB")
        record.add(f"{states} states: ms per episode", row["ms_per_episode"], "ms")
        record.add(f"{states} states: between-episode update", row["update_ms"], "ms")
        record.add(f"{states} states: stored entries", row["entries"], "entries")
    by_size = {row["states"]: row for row in rows}
    if 256 in by_size and 4096 in by_size:
        growth = by_size[4096]["ms_per_episode"] / by_size[256]["ms_per_episode"]
        print(f"time per episode from 256 to 4,096 states: x{growth:.2f} (target <= 10)")
        record.add("episode time growth 256 -> 4096 states", growth, "x", ("<=", 10.0))
    if rows:
        RESULTS.mkdir(parents=True, exist_ok=True)
        plot(rows, RESULTS / "scaling.png")
    if args.solver:
        print("| states | LU warm | Gauss-Seidel warm | LU cold | Gauss-Seidel cold | "
              "largest Q difference | entries |")
        print("|---|---|---|---|---|---|---|")
        for states in args.solver_sizes:
            states = round(states**0.5) ** 2
            row = solver_crossover(states, min(args.episodes, 40))
            print(f"| {states:,} | {row['direct_warm_ms']:.3f} ms | {row['sweeps_warm_ms']:.3f} ms"
                  f" | {row['direct_cold_ms']:.3f} ms | {row['sweeps_cold_ms']:.3f} ms | "
                  f"{row['largest_q_difference']:.1e} | {row['entries']:,} |", flush=True)
            for key, label in (("direct_warm_ms", "exact LU solve, warm"),
                               ("sweeps_warm_ms", "Gauss-Seidel solve, warm"),
                               ("direct_cold_ms", "exact LU solve, cold"),
                               ("sweeps_cold_ms", "Gauss-Seidel solve, cold")):
                record.add(f"{states} states: {label}", row[key], "ms")
            record.add(f"{states} states: largest Q difference", row["largest_q_difference"],
                       "", ("<=", 1e-9))
    if args.taxi:
        import tactile_rl

        tree = baseline_tree(args.base_rev)
        current = Path(next(iter(tactile_rl.__path__))).parent  # the tree this run imports
        here, base = [], []
        for _ in range(3):
            here.append(taxi_ms(current, args.taxi_episodes))
            base.append(taxi_ms(tree, args.taxi_episodes))
        for key, clock in (("ms_per_episode", "wall clock"), ("cpu_ms_per_episode", "CPU time")):
            now = statistics.median(run[key] for run in here)
            before = statistics.median(run[key] for run in base)
            print(f"Taxi-v4 by the {clock}: {now:.1f} ms per episode, {before:.1f} at "
                  f"{args.base_rev}: x{before / now:.2f} faster (target >= 3)")
            suffix = "" if clock == "wall clock" else " (CPU time)"
            record.add(f"Taxi-v4 ms per episode{suffix}", now, "ms")
            record.add(f"Taxi-v4 ms per episode at {args.base_rev}{suffix}", before, "ms")
            record.add(f"Taxi-v4 speed-up{suffix}", before / now, "x", (">=", 3.0))
    record.write()


if __name__ == "__main__":
    main()
