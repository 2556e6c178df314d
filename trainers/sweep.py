"""``tactile-rl sweep``: a grid of ``explore`` or ``exploit`` options times seeds, one run each.

``tactile-rl sweep --grid inskills=4,7,10 --grid w_q=0.1,0.2 --seeds 0-19`` runs
``tactile-rl explore`` once per cell of the grid (3 x 2 values x 20 seeds = 120 runs). Any
option of the command is a grid key (its name without the dashes, ``_`` or ``-`` alike); a
key with one value fixes it for every cell (``--grid episodes=100``); a flag takes
``true``/``false``. ``--command exploit`` sweeps task runs the same way.

The sweep folder (``--sweep-dir``)::

    sweep.json               the sweep: command, grid, seeds (a rerun must be the same sweep;
                             more values or seeds may be added)
    runs/<cell>/             each cell's ordinary run folder (as the command writes it)
    cells/<cell>.json        each cell's state (done or failed, with its error), wall time
                             and attempts
    logs/<cell>.log          what the cell's command printed (with a failure's traceback)
    summary.csv, summary.json  every cell's parameters, state and summary figures
                             (:mod:`tactile_rl.trainers.run_summary`) and wall time
    <figure>-vs-<param>.png  one figure against one parameter: the mean over seeds with its
                             95% interval (Student's t), one line per value of the other keys

A cell is named by its values and seed, e.g. ``inskills=4,w_q=0.1,seed=3``.

Rerunning the same command resumes the sweep: cells that are done are skipped, a cell with a
``last.pt`` continues from it (``--resume``, bit-exactly), and failed cells are tried again.
A cell that fails (an error, a non-zero exit, a worker that died) is recorded with its error
and the others go on; the summary names the failed cells and the command exits 1.

Executors (:mod:`tactile_rl.trainers.executors`): ``--workers N`` local processes of one torch
thread each
(the default, 2), or ``--ray`` (a local Ray instance) or ``--ray ADDRESS`` (a running cluster;
the sweep folder must then be on a file system every node shares). A cell's run folder does
not depend on the executor: the same sweep gives the same run folders and the same table
(the wall times aside).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import importlib
import io
import json
import math
import shlex
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactile_rl.atomic import write_text_atomically
from tactile_rl.trainers.cli_parser import CommandParser
from tactile_rl.trainers.executors import (
    LOCAL_RAY,
    Executor,
    Failure,
    RayExecutor,
    executor_from_args,
)
from tactile_rl.trainers.locations import RUNS_ROOT
from tactile_rl.trainers.options.output_folder import check_output_folder
from tactile_rl.trainers.options.sweep import COMMANDS
from tactile_rl.trainers.run import CONFIG_FILE, METRICS_FILE, RunFolder
from tactile_rl.trainers.run_summary import FIGURES, summary_figures
from tactile_rl.trainers.sweep_grid import (
    GridError,
    combinations,
    command_parser,
    parse_grid,
    parse_seeds,
)

SWEEP_FILE, SUMMARY = "sweep.json", "summary"
DONE, FAILED, PENDING = "done", "failed", "pending"
RUNNING, INTERRUPTED = "running", "interrupted"
"""A cell being run (or whose sweep was killed outright), and one stopped by Ctrl-C."""
DEFAULT_FIGURE = {"explore": "coverage_episode", "exploit": "task_success"}
"""The figure plotted unless ``--plot-figure`` names another (an exploration sweep of another
env than the chain walk plots ``full_coverage_episode``)."""


def default_figure(command: str, grid: list[tuple[str, list[str]]]) -> str:
    """The figure a sweep plots by default: the chain's coverage for the chain walk, the
    first episode of full coverage for another env."""
    envs = [value for key, values in grid if key == "env" for value in values]
    if command == "explore" and envs and any(env != "chain-walk" for env in envs):
        return "full_coverage_episode"
    return DEFAULT_FIGURE[command]


# ---- the cells ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Cell:
    """One run of the sweep: its values, seed and where everything goes (picklable)."""

    name: str
    command: str
    values: tuple[tuple[str, str], ...]
    seed: int
    argv: tuple[str, ...]
    """The command's options (without ``--resume``, added when the run folder has a
    ``last.pt``)."""
    sweep_dir: str

    @property
    def run_dir(self) -> Path:
        return Path(self.sweep_dir) / "runs" / self.name

    @property
    def status_path(self) -> Path:
        return Path(self.sweep_dir) / "cells" / f"{self.name}.json"

    @property
    def log_path(self) -> Path:
        return Path(self.sweep_dir) / "logs" / f"{self.name}.log"


def cell_name(values: Sequence[tuple[str, str]], seed: int) -> str:
    """``key=value,...,seed=S`` (path separators in a value made safe)."""
    return ",".join(f"{k}={v.replace('/', '_').replace(' ', '_')}"
                    for k, v in [*values, ("seed", str(seed))])


def plan(command: str, grid: list[tuple[str, list[str]]], seeds: list[int], sweep_dir: Path,
         parser: CommandParser) -> list[Cell]:
    """Every cell of the grid times the seeds, each checked as the command would parse it
    (:func:`~tactile_rl.trainers.sweep_grid.combinations`) and, for explore, by its whole
    run config."""
    module = importlib.import_module(COMMANDS[command])
    cells = []
    for values, words in combinations(grid, parser):
        for seed in seeds:
            name = cell_name(values, seed)
            cell = Cell(name, command, values, seed,  # absolute: a Ray worker is elsewhere
                        (*words, "--seed", str(seed), "--quiet"), str(sweep_dir.absolute()))
            argv = [*cell.argv, "--run-dir", str(cell.run_dir)]
            try:
                args = parser.parse_args(argv)
                if hasattr(module, "config_from_args"):  # explore: the whole config checked
                    module.config_from_args(args)
            except (GridError, ValueError) as error:
                shown = " ".join(f"{k}={v}" for k, v in values)
                raise GridError(f"--grid {shown}: {error}") from None
            cells.append(cell)
    return cells


# ---- one cell --------------------------------------------------------------------------------
def read_status(path: Path) -> dict[str, Any] | None:
    """A cell's recorded state (None if it has none or the file is unreadable)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_status(cell: Cell, state: str, error: str | None, seconds: float) -> dict[str, Any]:
    """Record the cell's state after an attempt of ``seconds`` (wall times add up over
    attempts)."""
    previous = read_status(cell.status_path) or {}
    status = {"cell": cell.name, "state": state, "error": error,
              "wall_time_s": float(previous.get("wall_time_s", 0.0)) + seconds,
              "attempts": int(previous.get("attempts", 0)) + 1}
    cell.status_path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomically(cell.status_path, json.dumps(status, indent=1) + "\n")
    return status


def mark_running(cell: Cell) -> None:
    """Record that the cell's attempt has started (its earlier attempts' times kept), so
    that a sweep stopped by Ctrl-C knows which cells it interrupted."""
    previous = read_status(cell.status_path) or {}
    status = {**previous, "cell": cell.name, "state": RUNNING, "error": None,
              "started": time.time()}
    cell.status_path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomically(cell.status_path, json.dumps(status, indent=1) + "\n")


def mark_interrupted(cell: Cell) -> bool:
    """Record a cell left running by Ctrl-C as interrupted (its attempt's time counted);
    False if it was not running."""
    status = read_status(cell.status_path) or {}
    if status.get("state") != RUNNING:
        return False
    seconds = max(0.0, time.time() - float(status.get("started", time.time())))
    write_status(cell, INTERRUPTED, "interrupted (Ctrl-C); rerun the sweep to resume it",
                 seconds)
    return True


def run_cell(cell: Cell) -> dict[str, Any]:
    """Run (or resume) one cell's command in its run folder and record how it ended; never
    raises for the cell's own errors (they are recorded). Ctrl-C (the command's own
    interrupted exit, or a ``KeyboardInterrupt``) records the cell as interrupted and raises
    ``KeyboardInterrupt``, so that the sweep stops."""
    from tactile_rl.trainers.cli import EXIT_INTERRUPTED, quiet_libraries

    quiet_libraries()  # as the command line does (a Ray worker has not run it)
    mark_running(cell)
    folder = RunFolder(cell.run_dir)
    argv = [*cell.argv, "--run-dir", str(cell.run_dir)]
    if folder.last.is_file():
        argv.append("--resume")
    elif folder.holds_run():  # stopped before its first checkpoint: nothing to resume from
        for name in (CONFIG_FILE, METRICS_FILE):
            (cell.run_dir / name).unlink(missing_ok=True)
    output = io.StringIO()
    start = time.perf_counter()
    error = None
    interrupted = False
    with contextlib.redirect_stdout(output), contextlib.redirect_stderr(output):
        print(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} tactile-rl {cell.command} "
              f"{shlex.join(argv)}")
        try:
            module = importlib.import_module(COMMANDS[cell.command])
            code = int(module.run(command_parser(cell.command).parse_args(argv)))
            interrupted = code == EXIT_INTERRUPTED
            if code != 0 and not interrupted:
                said = [line for line in output.getvalue().splitlines() if line.strip()]
                error = (f"tactile-rl {cell.command} exited with status {code}"
                         + (f": {said[-1].strip()}" if len(said) > 1 else ""))
        except KeyboardInterrupt:
            interrupted = True
        except (Exception, SystemExit) as raised:
            traceback.print_exc()
            error = Failure.of(raised).error
    seconds = time.perf_counter() - start
    cell.log_path.parent.mkdir(parents=True, exist_ok=True)
    with cell.log_path.open("a") as log:
        log.write(output.getvalue())
    if interrupted:
        mark_interrupted(cell)
        raise KeyboardInterrupt
    return write_status(cell, FAILED if error else DONE, error, seconds)


# ---- the sweep -------------------------------------------------------------------------------
def check_sweep_file(sweep_dir: Path, command: str, grid: list[tuple[str, list[str]]],
                     seeds: list[int]) -> None:
    """Record the sweep in ``sweep.json``; a folder holding another sweep (another command or
    other keys) is refused. Values and seeds may be added to a sweep."""
    path = sweep_dir / SWEEP_FILE
    wanted = {"command": command, "keys": [key for key, _ in grid],
              "grid": {key: values for key, values in grid}, "seeds": seeds}
    saved = read_status(path)
    if saved is not None and (saved.get("command"), saved.get("keys")) != (command,
                                                                           wanted["keys"]):
        over = ", ".join(saved.get("keys") or []) or "seeds only"
        raise GridError(f"--sweep-dir {sweep_dir} holds another sweep (tactile-rl "
                        f"{saved.get('command')} over {over}): choose another --sweep-dir")
    sweep_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomically(path, json.dumps(wanted, indent=1) + "\n")


def sees(path: str) -> bool:
    """Whether ``path`` exists where this runs (a worker's view of the sweep folder)."""
    return Path(path).is_file()


def check_shared(executor: Executor, sweep_dir: Path) -> None:
    """On a Ray cluster, check that its workers see the sweep folder (they write the run
    folders there): one probe task."""
    if not isinstance(executor, RayExecutor) or executor.address == LOCAL_RAY:
        return
    probe = str((sweep_dir / SWEEP_FILE).resolve())
    if not all(seen for _, seen in executor.imap(sees, [probe])):
        raise GridError(f"--ray {executor.address}: the cluster's workers do not see "
                        f"--sweep-dir {sweep_dir} ({probe}): put it on a file system every "
                        f"node shares (e.g. NFS), at the same path")


def table(cells: list[Cell]) -> list[dict[str, Any]]:
    """Every cell's values, seed, state, error, summary figures and wall time."""
    rows = []
    for cell in cells:
        status = read_status(cell.status_path) or {}
        rows.append({**dict(cell.values), "seed": cell.seed, "cell": cell.name,
                     "state": status.get("state", PENDING), "error": status.get("error"),
                     **summary_figures(cell.run_dir),
                     "wall_time_s": status.get("wall_time_s"),
                     "attempts": status.get("attempts", 0)})
    return rows


def write_table(sweep_dir: Path, rows: list[dict[str, Any]], keys: list[str]) -> None:
    """``summary.csv`` and ``summary.json`` (with the failed cells named)."""
    text = io.StringIO(newline="")
    fields = list(rows[0]) if rows else [*keys, "seed", "cell", "state"]
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    writer.writerows({k: "" if v is None else v for k, v in row.items()} for row in rows)
    write_text_atomically(sweep_dir / f"{SUMMARY}.csv", text.getvalue())
    data = {"keys": keys, "figures": list(FIGURES),
            "done": sum(r["state"] == DONE for r in rows),
            "failed": [r["cell"] for r in rows if r["state"] == FAILED],
            "interrupted": [r["cell"] for r in rows if r["state"] == INTERRUPTED],
            "pending": [r["cell"] for r in rows if r["state"] == PENDING], "runs": rows}
    write_text_atomically(sweep_dir / f"{SUMMARY}.json", json.dumps(data, indent=1) + "\n")


def mean_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """The mean and its ``level`` interval by Student's t over ``values`` (one value: the
    value itself both ways)."""
    from scipy import stats

    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, mean, mean
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = float(stats.t.ppf((1 + level) / 2, n - 1)) * sd / math.sqrt(n)
    return mean, mean - half, mean + half


def plot_points(rows: list[dict[str, Any]], figure: str, against: str, keys: list[str]
                ) -> dict[str, list[dict[str, Any]]]:
    """Per line (the values of the keys other than ``against``; "" if there are none), per
    value of ``against``: the mean of ``figure`` over the done seeds, its 95% interval, and
    how many seeds had a value (a run that never got there has none)."""
    others = [k for k in keys if k != against]
    grouped: dict[str, dict[str, list[dict[str, Any]]]] = {}  # line -> x -> rows, one pass
    for row in rows:
        label = ", ".join(f"{k}={row[k]}" for k in others)
        grouped.setdefault(label, {}).setdefault(str(row[against]), []).append(row)
    lines: dict[str, list[dict[str, Any]]] = {}
    for label, xs in grouped.items():
        points = []
        for x, group in xs.items():
            found = [float(r[figure]) for r in group
                     if r["state"] == DONE and r[figure] is not None]
            point: dict[str, Any] = {against: x, "seeds": len(group), "with_value": len(found)}
            if found:
                point["mean"], point["ci95_low"], point["ci95_high"] = mean_interval(found)
            points.append(point)
        lines[label] = points
    return lines


def plot(path: Path, lines: dict[str, list[dict[str, Any]]], figure: str, against: str,
         title: str) -> None:
    """The figure's mean over seeds with its 95% interval, one line per other-key value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tactile_rl.recordings import is_number

    fig, ax = plt.subplots(figsize=(6, 4))
    labels = [p[against] for p in next(iter(lines.values()), [])]
    numeric = all(is_number(x) for x in labels)
    for label, points in lines.items():
        shown = [p for p in points if "mean" in p]
        xs = [float(p[against]) if numeric else labels.index(p[against]) for p in shown]
        means = [p["mean"] for p in shown]
        errors = [[p["mean"] - p["ci95_low"] for p in shown],
                  [p["ci95_high"] - p["mean"] for p in shown]]
        ax.errorbar(xs, means, yerr=errors, marker="o", capsize=4, label=label)
        for x, p in zip(xs, shown, strict=True):
            if p["with_value"] < p["seeds"]:
                ax.annotate(f"{p['with_value']}/{p['seeds']}", (x, p["mean"]),
                            textcoords="offset points", xytext=(6, 6), fontsize=7)
    if not numeric:
        ax.set_xticks(range(len(labels)), labels)
    ax.set_xlabel(against)
    ax.set_ylabel(f"{figure} (mean over seeds, 95% interval)")
    ax.set_title(title, fontsize=9)
    if len(lines) > 1:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    executor = executor_from_args(args)
    command = args.sweep_command
    parser = command_parser(command)
    grid = parse_grid(args.grid, parser, command)
    seeds = parse_seeds(args.seeds)
    keys = [key for key, _ in grid]
    varied = [key for key, values in grid if len(values) > 1]
    figure = args.plot_figure or default_figure(command, grid)
    against = args.plot_against
    if against is not None:
        against = against.lstrip("-").replace("-", "_")
        if against not in keys:
            raise GridError(f"--plot-against {args.plot_against}: not a --grid key (the keys: "
                            f"{', '.join(keys) or 'none'})")
    elif varied:
        against = varied[0]
    sweep_dir = args.sweep_dir or RUNS_ROOT / "-".join(["sweep", command, *keys])
    check_output_folder(sweep_dir, "--sweep-dir")
    cells = plan(command, grid, seeds, sweep_dir, parser)
    check_sweep_file(sweep_dir, command, grid, seeds)
    check_shared(executor, sweep_dir)
    done = [c for c in cells if (read_status(c.status_path) or {}).get("state") == DONE]
    todo = [c for c in cells if c not in done]
    resumed = sum(RunFolder(c.run_dir).last.is_file() for c in todo)
    print(f"sweep: {len(cells)} runs of tactile-rl {command} in {sweep_dir}: "
          f"{len(done)} done, {resumed} to resume from last.pt, {len(todo) - resumed} to "
          f"start; on {executor.describe()}", flush=True)
    start, begun = time.perf_counter(), time.time()
    try:
        for count, (index, outcome) in enumerate(executor.imap(run_cell, todo, errors=True),
                                                 1):
            cell = todo[index]
            if isinstance(outcome, Failure):  # the worker itself failed (died, lost)
                with cell.log_path.open("a") as log:
                    log.write(outcome.traceback)
                outcome = write_status(cell, FAILED, outcome.error, 0.0)
            said = (f"FAILED: {outcome['error']}" if outcome["state"] == FAILED
                    else f"done in {outcome['wall_time_s']:.1f} s")
            print(f"sweep: {count}/{len(todo)} {cell.name} {said} "
                  f"({time.perf_counter() - start:.0f} s)", flush=True)
    except KeyboardInterrupt:  # the executor has stopped its workers
        for cell in todo:
            mark_interrupted(cell)
        rows = table(cells)
        write_table(sweep_dir, rows, keys)
        stopped = [c.name for c in todo if (read_status(c.status_path) or {}).get(
            "state") == INTERRUPTED and c.status_path.stat().st_mtime >= begun]
        left = sum(r["state"] == PENDING for r in rows)
        print(f"sweep: interrupted: {len(stopped)} run(s) stopped "
              f"({', '.join(stopped) or 'none'}), {left} not started; rerun the same command "
              f"to resume", flush=True)
        raise
    rows = table(cells)
    write_table(sweep_dir, rows, keys)
    failed = [r["cell"] for r in rows if r["state"] == FAILED]
    shown = f"wrote {sweep_dir / (SUMMARY + '.csv')} and .json"
    if against is not None:
        lines = plot_points(rows, figure, against, keys)
        picture = sweep_dir / f"{figure}-vs-{against}.png"
        plot(picture, lines, figure, against,
             f"tactile-rl sweep: {command}, seeds {args.seeds} ({len(seeds)} per point)")
        shown += f" and {picture}"
        for label, points in lines.items():
            text = "; ".join(
                f"{against}={p[against]}: " + (f"{p['mean']:.3g} [{p['ci95_low']:.3g}, "
                                               f"{p['ci95_high']:.3g}]" if "mean" in p
                                               else "none")
                + (f" ({p['with_value']}/{p['seeds']} seeds)"
                   if p["with_value"] < p["seeds"] else "")
                for p in points)
            print(f"sweep: {figure}{f' ({label})' if label else ''}: {text}")
    print(f"sweep: {len(rows) - len(failed)} of {len(rows)} runs done"
          + (f"; {len(failed)} failed: {', '.join(failed)} (errors in the summary and "
             f"{sweep_dir / 'logs'}; rerun the same command to retry them)" if failed else "")
          + f"; {shown}")
    return 1 if failed else 0
