"""Write ``docs/benchmarks.md`` from the benchmarks' records (``benchmarks/results/*.json``).

Each section says what one script measures and against which targets (a fixed description
below), then its latest figures and the conditions they were measured under, as its record
holds them. A script without a record is listed as not measured.

Run: ``python benchmarks/report.py [--results DIR] [--out PATH]``; ``make bench`` runs every
benchmark, then this.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from tactile_rl.atomic import write_bytes_atomically

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
PAGE = ROOT / "docs" / "benchmarks.md"


@dataclass(frozen=True)
class Benchmark:
    script: str  # the file name in benchmarks/ without .py, and its record's name
    title: str
    command: str  # how `make bench` runs it
    description: str


BENCHMARKS = (
    Benchmark("lspi", "LSPI solve times", "python benchmarks/lspi.py", """\
Medians of several runs at torch's default thread count. The script never sets torch to two
threads itself: with torch 2.13.0's CPU wheel, an explicit `torch.set_num_threads(2)` makes a
batched float64 solve of 400 x 400 systems fail in oneMKL ("Parameter 6 was incorrect on entry
to DLASWP") and hang, while the default count (also two on a 2-core machine) works.

- (a) `lspi_from_samples` on 50,000 transitions of a random sparse MDP (36 states, 15 actions,
  3 successors per pair). Target: at most 50 ms.
- (b) The model solve at the finger's size (36 states, 8 primitives and 7 module actions,
  8 modules at once: `model_terms`, then `policy_iteration`), from a cold start and
  warm-started from the previous policy. Target: at most 2 ms, held against the warm-started
  solve, which is the one the agent runs between episodes; the cold solve is shown beside it.
- (c) The same at 400 states. Target: at most 100 ms for the cold solve.
- (d) The compiled solver the agent runs between episodes
  (`tactile_rl.agent.solve.solve_modules`) on the model of one finger-sized agent (36 states,
  8 primitives, 5 inSkills: 7 modules), cold and warm-started, and per agent for 500 such
  agents in one call. No target.

(a)-(c) time the library's generic torch LSPI; (d) is what the curious agent spends."""),
    Benchmark("agent", "Curious-agent episodes per second", "python benchmarks/agent.py", """\
Episodes per second of one curious agent (k = 4 inSkills) on the chain walk. An episode is
all of it: 25 primitive steps through the call stack, then the model update, the
abstractor's and LSPI for the 6 modules. The baseline is the project's earlier single-agent
engine, commit `2986231` (the call stack stepped in Python and NumPy around compiled
end-of-episode updates; it ran at about 570 episodes/s alone when it was current): its tree is
extracted from git into the cache folder and timed in a subprocess with the same Python,
alternating run by run with the current engine so that both see the same load. Each rate is
given by the wall clock and by the process's CPU time, which a loaded machine inflates less;
medians of 5 runs of 300 episodes. The first block starts at torch's default thread count
(the agent itself switches torch to one thread at its first episode), the second at one
thread. A batch of 100 agents learning together is timed too, in agent-episodes per second
(medians of 3 runs of 40 episodes), without a target.

Targets: at least 1,000 episodes/s, and at least 2x the baseline engine."""),
    Benchmark("signal_pipeline", "Signal pipeline speed", "python benchmarks/signal_pipeline.py",
              """\
The spectrum transform and the abstractors that cluster its output; medians of several runs.

- (s) Streaming `SpectrumTransform` throughput in windows/s on the finger's [16, 125]
  windows with 3 channels kept, one window per call and batches of 256, through
  `.spectrum(tensor)` and through the TensorDict call; and the first fit of 20-means on
  4000 x 164 features (best of 10 seedings). Measured at torch's default threads with the
  library's one-thread switch (`tactile_rl.threads.AUTO_ONE_THREAD`) off, then with it on
  (the library's default: torch goes to one thread before small work), then at one thread
  set by hand.
- (a) `SpectrumTransform` on one batch of 500 windows of [16, 125] (0.33 s of the finger at
  380 Hz), with all 16 channels kept and with the paper's 3; and the IIR filter stage alone,
  the torch block filter against `scipy.signal.sosfilt` with its state carried (the
  alternative measured before the choice).
- (b) k-means (k = 5) on 500 observations of 3 x 63 features: one episode's update (20 new
  observations into the full buffer, then warm-started Lloyd iterations) and the first fit
  (best of 10 greedy k-means++ seedings).
- (c) The autoencoder abstractor's update on the same data (5 epochs; its first update runs
  20).

No targets: the figures show what the thread settings and the call forms cost. On a busy
machine two torch threads can be far slower than one, as they wait for each other; that is
why the library switches to one thread, and the switch is one way because setting two threads
again triggers the oneMKL fault described under the LSPI benchmark. The TensorDict call costs
a fixed overhead per call over `.spectrum(tensor)`: stream single windows through
`.spectrum`, or batch them."""),
    Benchmark("finger_sim", "The simulated finger's cost per primitive",
              "python benchmarks/finger_sim.py", """\
One primitive (one MEMS window, 0.329 s of simulated time) on four paths, interleaved in
rounds within one run (40 primitives x 7 rounds by default, on the 320 um grating; medians of
the per-round means, so that the paths compare like with like on a shared machine):

- `physics`: the plain `FingerSimulation` step (MuJoCo at 1140 Hz and the 16-channel MEMS
  synthesis at 4560 Hz, decimated to 380 Hz);
- `env`: the same through the TorchRL `SimulatedFingerEnv`;
- `physics + spectrum`: the plain step, then the streaming spectrum of its window by hand,
  with no TorchRL at all;
- `world`: what training runs,
  `TorchRLWorld(TransformedEnv(SimulatedFingerEnv, SpectrumTransform))`.

The env overhead is `world - (physics + spectrum)` (TorchRL's tensordicts, the transform's
hooks, the world's conversions), as a share of the physics step. Target: at most 10%. It is
quoted by CPU time, the steadier measure on a shared machine (other processes' share of the
cores is not in it), and by the wall clock beside it. The real-time factor is simulated
seconds per wall second. Measured at torch's default threads with the library's one-thread
switch held off, then at one thread, which is what training uses."""),
    Benchmark("update", "Between-episode update on the simulated finger",
              "python benchmarks/update.py", """\
Everything `CuriousAgent.end_episode` does after an episode: the Markov model's update with
the episode's samples, the k-means abstractor's (warm-started, on the last 500 spectra) and
LSPI for all 7 modules (5 inSkills, the explorer, the progressor) on the 36-state finger
model. It is timed around the real `end_episode` of finger exploration episodes on the
coarse textile with Table 1's finger parameters, in the world training uses
(`TorchRLWorld(TransformedEnv(SimulatedFingerEnv, SpectrumTransform))`); each part is timed by
wrapping the agent's own methods. Medians over episodes 6-100: the first 5 are left out, as
their k-means starts from k-means++ and the buffer is still filling. Measured at torch's
default threads with the library's one-thread switch held off, then at one thread.

Target: at most 10 ms for the whole update."""),
    Benchmark("hardware", "Hardware env overhead against the emulator",
              "python benchmarks/hardware.py 60", """\
The hardware env (`FingerHardwareEnv`) stepping against the finger's emulator at 1x real time,
run as its own `tactile-rl emulate` process as a user runs it, over a pty (the motion
controllers' serial protocol) and loopback UDP (the MEMS stream); 60 steps, torch at one
thread as exploration runs the finger. A step's window is the 125 samples after the last one
received before its move command, so its nominal wall time is 125 / 380 Hz = 328.9 ms; the
overhead is the mean step time minus that (the serial commands, the position reads, the hold
commands and the window assembly). Also the time each step spends outside waiting for
samples, and the windows lost.

Target: a mean overhead of at most 5 ms. On a shared machine a few steps that stall for tens
of milliseconds pull the mean up while the median stays at the nominal step."""),
    Benchmark("cli", "Command-line answer times", "python benchmarks/cli.py", """\
How fast the command line answers: `--help` of the command and of each subcommand, and some
argument errors, each run as a user runs it (a fresh `tactile-rl` process, from a folder
outside the checkout, with an empty cache folder: nothing is cached, every parser is built
from the light options modules, which import no torch); the median of 3 runs per form, beside
`python -c pass` (the interpreter's own start-up).

Target: each form under 0.3 s."""),
    Benchmark("fig5", "Figure 5's whole experiment", "python benchmarks/fig5.py", """\
Exactly what `tactile-rl reproduce fig5` runs: 500 repeats, each agent's repeats as batches
(units) of 125 curious agents, pretraining included, in two forked worker processes of one
torch thread each. It records the wall time, the CPU time of all its processes (the workers'
included: on a loaded machine the wall time says little), the agent-steps per second and each
agent's own seconds (its units added up). Then, in the same run, the single-agent loop on 3
repeats of the costliest agent (k = 10: 200 curious episodes, then 40 task episodes) against
the batched path's seconds per repeat.

Target: at most 30 s of wall time for the whole figure. With `--base-rev REV` (issue 24: no
slower than before the sparse model) the same experiment is then timed on this tree and at
REV in their own processes, alternating, best of 2 rounds each, and both must give the same
Figure 5 counts."""),
    Benchmark("fig5_parts", "Where Figure 5's time goes", "python benchmarks/fig5_parts.py",
              """\
One unit of Figure 5 (125 agents, the seeds of its first repeats, 200 curious episodes)
pretrained per k (4, 7 and 10 inSkills) in one process at one torch thread, as the workers
run, with each part timed where the agent calls it, in microseconds per agent-episode:

- `episode`: the compiled call-stack episode (`EpisodeRunner.run`);
- `model update`: the samples applied to the model and its long-term reward (Eq. 10), of
  which `long-term reward` is that kernel alone;
- `module solver`: the compiled policy iteration of every module, with the mean
  policy-iteration steps per module over the run;
- `total`: the whole `run_episode` (the rest is Python between the parts).

A row with 2 agents, whose models stay in the CPU cache, beside the 125 shows how much of a
batched agent-episode is spent waiting for memory. No target: it explains Figure 5's."""),
    Benchmark("scaling", "Scaling with the number of states",
              "python benchmarks/scaling.py --large --solver --taxi", """\
Open n x n grids written in the script (4 actions, the intended move with probability 2/3,
each other direction 1/9; 100-step episodes from the centre; k = 4 inSkills on an equal
division of the state index) at 64, 256, 1,024, 4,096 and 16,384 states, each in its own
process: peak RSS above an interpreter with torch, NumPy, numba and the agent imported, the
checkpoint's size (`last.pt` as the agent's `state_dict` saves it: checkpoint format 4 holds
only the model's entries), the compact model's own arrays, ms per episode after the
first 10 of 60, the between-episode update (median) and the model's stored entries. The
plot of time against entries is `benchmarks/results/scaling.png`. Then the module solve's two
policy evaluations (the exact LU solve and warm-started Gauss-Seidel) on the same grids after
40 episodes, warm and cold, with their Q's largest difference: the crossover
`DIRECT_STATES` (docs/design.md#sparse-solver) is read from it. Last, Taxi-v4 (500 states,
6 actions, 25-step episodes through TorchRL's `GymEnv`) on this tree and on the commit before
the sparse model, three times each, alternating, by the wall clock and by the process's CPU
time (which a loaded machine inflates less).

Targets (issue 24): at 4,096 states at most 1 GB of RSS above the interpreter; from 256 to
4,096 states the time per episode grows at most 10x; `last.pt` at most 10 MB at 4,096 states;
Q within 1e-9 between the two evaluations; Taxi-v4 at least 3x faster than before."""),
    Benchmark("sweep", "Sweeps on the local pool and on Ray", "python benchmarks/sweep.py", """\
The same chain-walk sweep, `tactile-rl sweep --grid inskills=4 --grid episodes=30 --seeds
0-19` (20 runs), on the local pool (two forked worker processes of one torch thread), on a
local Ray instance (`ray.init(num_cpus=2)`, its start-up counted and shown alone) and on the
pool again, each into its own temporary sweep folder. The machine's load drifts, so Ray's
overhead is taken against the mean of the two pool runs. Each wall time runs from the start
of the sweep to its table. The record also says whether the three sweeps wrote the same run
folders (the locks' PIDs aside).

Target: Ray's overhead over the pool at most 15% on 2 cores. The pool forks its workers and
so has almost no start-up, while Ray's fixed cost (`ray.init`, then every Ray worker
importing torch, TorchRL and the project) dominates small sweeps: on one machine use the
pool; Ray is for sweeps too large for it."""),
    Benchmark("foreign_env", "Stepping a foreign env (gymnasium's FrozenLake)",
              "python benchmarks/foreign_env.py", """\
The world of `--env gym:FrozenLake-v1` at one torch thread: `TorchRLWorld.step` over
`GymnasiumBatch` (B gymnasium envs in lockstep as one TorchRL env; TorchRL's `step`, its
partial `maybe_reset` when a member's episode ended, and the world's own work), per step at
B = 1 and per
agent-step at B = 32, with uniformly drawn actions. For reference: the raw gymnasium step
(`env.step`, and a reset at an episode's end) and TorchRL's own `GymEnv.step_and_maybe_reset`.
Then whole curious episodes (k = 4, tau_e = 100: the decisions, the world and the
end-of-episode updates) per agent-step at B = 1 and B = 32, without a target. Medians of 5
blocks.

Targets: at most 400 us per step at B = 1, at most 60 us per agent-step at B = 32."""),
)


class RecordError(ValueError):
    """A record file that cannot be read as a benchmark record."""


def anchor(title: str) -> str:
    """The anchor that MkDocs and GitHub both give a heading of plain words."""
    kept = "".join(c for c in title.lower() if c.isalnum() or c in " -")
    return kept.replace(" ", "-")


def number(value: float | int) -> str:
    """A figure as the page shows it: the record's value, with thousands separators."""
    return f"{value:,}" if isinstance(value, int) else f"{value:,g}"


def load_records(folder: Path) -> dict[str, dict]:
    """Every ``<script>.json`` in ``folder``, by script; a file of no known script is an error."""
    known = {benchmark.script for benchmark in BENCHMARKS}
    records = {}
    for path in sorted(folder.glob("*.json")):
        if path.stem not in known:
            raise RecordError(f"{path}: no benchmark named {path.stem!r} in benchmarks/report.py")
        try:
            record = json.loads(path.read_text())
            if not isinstance(record["figures"], list) or not isinstance(
                    record["conditions"], dict):
                raise TypeError("figures must be a list and conditions an object")
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise RecordError(f"{path}: not a benchmark record ({error})") from None
        records[path.stem] = record
    return records


def conditions_line(record: dict) -> str:
    c = record["conditions"]
    load = c.get("load_average")
    parts = [f"measured {c.get('date', '?')}", f"commit `{c.get('commit', '?')}`"
             + (" with uncommitted changes" if c.get("uncommitted_changes") else ""),
             "load average before the run " + (", ".join(f"{x:.2f}" for x in load)
                                               + " (1, 5, 15 min)" if load else "unknown"),
             f"{c.get('cpus', '?')} CPUs ({c.get('cpu_model', '?')})",
             f"torch {c.get('torch', '?')} at {c.get('torch_threads', '?')} thread(s) by default",
             f"Python {c.get('python', '?')}"]
    arguments = c.get("arguments") or []
    parts.append(f"arguments `{' '.join(arguments)}`" if arguments else "default arguments")
    if "duration_s" in record:
        parts.append(f"the measurements took {number(record['duration_s'])} s")
    return "; ".join(parts) + "."


def figures_table(record: dict) -> list[str]:
    lines = ["| figure | value | unit | target | met |", "|---|---|---|---|---|"]
    for figure in record["figures"]:
        target = figure.get("target")
        bound = f"{target['relation']} {number(target['value'])}" if target else ""
        met = "" if "met" not in figure else ("yes" if figure["met"] else "**no**")
        unit = figure["unit"] + (f" ({figure['note']})" if figure.get("note") else "")
        lines.append(f"| {figure['name']} | {number(figure['value'])} | {unit} | {bound} | "
                     f"{met} |")
    return lines


def targets_met(record: dict) -> str:
    held = [figure["met"] for figure in record["figures"] if "met" in figure]
    return f"{sum(held)} of {len(held)}" if held else "no target"


def render(records: dict[str, dict], results_shown: str) -> str:
    """The whole page for ``records`` (by script); ``results_shown`` names their folder."""
    lines = ["# Benchmarks", "",
             "<!-- Generated by `python benchmarks/report.py`: edit benchmarks/report.py, "
             "not this page. -->", "",
             f"This page is generated by `python benchmarks/report.py` from the records in "
             f"`{results_shown}/*.json`, which each script in `benchmarks/` writes when it "
             f"runs; `make bench` runs every benchmark and then the report. Do not edit it by "
             f"hand: run the benchmark again, then the report. Each record keeps the "
             f"conditions it was measured under. On a shared machine the figures move with "
             f"its load, so read them beside the load average before the run.", "",
             "| benchmark | measured | commit | load average before | targets met |",
             "|---|---|---|---|---|"]
    for benchmark in BENCHMARKS:
        record = records.get(benchmark.script)
        name = f"[`{benchmark.script}.py`](#{anchor(benchmark.title)})"
        if record is None:
            lines.append(f"| {name} | not measured | | | |")
            continue
        c = record["conditions"]
        load = c.get("load_average")
        lines.append(f"| {name} | {c.get('date', '?')} | `{c.get('commit', '?')}` | "
                     f"{load[0]:.2f} | {targets_met(record)} |" if load else
                     f"| {name} | {c.get('date', '?')} | `{c.get('commit', '?')}` | ? | "
                     f"{targets_met(record)} |")
    for benchmark in BENCHMARKS:
        record = records.get(benchmark.script)
        lines += ["", f"## {benchmark.title}", "",
                  f"`{benchmark.command}`", "", benchmark.description, ""]
        if record is None:
            lines.append(f"Not measured: there was no `{results_shown}/{benchmark.script}.json` "
                         f"when this page was generated.")
            continue
        lines += ["Latest run: " + conditions_line(record), "", *figures_table(record)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--results", type=Path, default=RESULTS,
                        help="the folder of the records (default: benchmarks/results)")
    parser.add_argument("--out", type=Path, default=PAGE,
                        help="the page to write (default: docs/benchmarks.md)")
    args = parser.parse_args(argv)
    if not args.results.is_dir():
        parser.error(f"--results {args.results}: no such folder")
    try:
        records = load_records(args.results)
    except RecordError as error:
        print(f"report.py: {error}", file=sys.stderr)
        return 1
    try:
        shown = args.results.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        shown = str(args.results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomically(args.out, render(records, shown).encode())
    print(f"{args.out}: {len(records)} of {len(BENCHMARKS)} benchmarks measured")
    return 0


if __name__ == "__main__":
    sys.exit(main())
