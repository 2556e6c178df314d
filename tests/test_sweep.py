"""``tactile-rl sweep``: grid and seeds, one run folder per cell, resume after a kill, failures,
the same run folders on local processes and on Ray."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tactile_rl.trainers import cli
from tactile_rl.trainers.executors import RayExecutor
from tactile_rl.trainers.sweep import mean_interval
from tactile_rl.trainers.sweep_grid import GridError, command_parser, parse_grid, parse_seeds

TINY = ["--grid", "episodes=2", "--grid", "checkpoint_every=1"]
"""Tiny chain-walk cells (2 episodes, a checkpoint after each)."""


def sweep(*argv: str) -> int:
    return cli.main(["sweep", *argv])


def folder_files(root: Path) -> dict[str, bytes]:
    """Every file of a sweep's run folders by relative path (the lock's PID aside)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != ".lock"}


def figures(path: Path) -> list[dict[str, str]]:
    """The summary table's rows without the wall times (which differ run to run)."""
    with path.open(newline="") as handle:
        return [{k: v for k, v in row.items() if k != "wall_time_s"}
                for row in csv.DictReader(handle)]


def test_seeds_and_grid_parse_as_written() -> None:
    assert parse_seeds("0-4,10") == [0, 1, 2, 3, 4, 10]
    assert parse_seeds("7") == [7]
    for bad, said in (("3-1", "backwards"), ("0-2,2", "given twice"), ("a", "'a'")):
        with pytest.raises(GridError, match=said):
            parse_seeds(bad)
    parser = command_parser("explore")
    assert parse_grid(["inskills=4,7,10", "w-q=0.1,0.2"], parser, "explore") == [
        ("inskills", ["4", "7", "10"]), ("w_q", ["0.1", "0.2"])]
    for bad, said in (("w_qq=1", "has no option --w-qq"), ("seed=1", "use --seeds"),
                      ("inskills", "expected KEY=V1"), ("inskills=4,4", "given twice")):
        with pytest.raises(GridError, match=said):
            parse_grid([bad], parser, "explore")


def test_bad_input_is_one_line_naming_the_option(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert sweep("--grid", "w_qq=0.1", "--sweep-dir", str(tmp_path)) == 2  # before torch
    assert capsys.readouterr().err.strip() == (
        "tactile-rl sweep: error: --grid w_qq=0.1: tactile-rl explore has no option --w-qq "
        "(see tactile-rl sweep --help)")
    assert sweep("--grid", "inskills=0,4", "--sweep-dir", str(tmp_path)) == 2
    assert "--grid inskills=0: --inskills must be >= 1" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()  # nothing ran


def test_student_t_interval_by_hand() -> None:
    # 1, 2, 3: mean 2, s = 1, t(0.975, 2 dof) = 4.302653, half-width 4.302653 / sqrt(3)
    mean, low, high = mean_interval([1.0, 2.0, 3.0])
    assert mean == 2.0
    assert high - mean == pytest.approx(4.302653 / 3 ** 0.5, rel=1e-6)
    assert mean - low == pytest.approx(high - mean)


def test_failing_cell_is_recorded_and_the_sweep_goes_on(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    missing = tmp_path / "missing.pt"
    code = sweep("--command", "exploit", "--grid", f"skills=chain-walk-k4,{missing}",
                 "--grid", "episodes=2", "--seeds", "0", "--workers", "1",
                 "--sweep-dir", str(tmp_path / "s"))
    out = capsys.readouterr().out
    assert code == 1
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    bad = f"skills={str(missing).replace('/', '_')},episodes=2,seed=0"
    assert summary["failed"] == [bad] and summary["done"] == 1
    failed = next(r for r in summary["runs"] if r["cell"] == bad)
    assert failed["error"] == f"CheckpointError: no checkpoint at {missing}"
    good = next(r for r in summary["runs"] if r["state"] == "done")
    assert good["episodes_run"] == 2 and good["task_success"] is not None
    assert f"1 failed: {bad}" in out


@pytest.mark.slow
def test_killed_sweep_reruns_only_the_missing_cells(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """20 cells; the sweep process is killed (SIGKILL) once 6 are done; the rerun (in this
    process, which has the imports already) skips those, their checkpoints untouched, and
    finishes the rest."""
    root = tmp_path / "s"
    argv = [sys.executable, "-m", "tactile_rl.trainers.cli", "sweep", "--grid", "inskills=2,4",
            *TINY,
            "--seeds", "0-9", "--workers", "1", "--sweep-dir", str(root)]
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               cwd=tmp_path)
    cells = root / "cells"

    def done() -> dict[str, str]:  # a cell's status file is written as it starts, too
        texts = {p.stem: p.read_text() for p in cells.glob("*.json")}
        return {name: text for name, text in texts.items() if '"state": "done"' in text}

    deadline = time.monotonic() + 240
    while len(done()) < 6:
        assert process.poll() is None, process.stderr.read() if process.stderr else ""
        assert time.monotonic() < deadline, "the sweep did not get going"
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    finished = done()
    assert 6 <= len(finished) < 20
    kept = {name: (root / "runs" / name / "last.pt").stat().st_mtime_ns for name in finished}
    assert sweep(*argv[4:]) == 0
    out = capsys.readouterr().out
    assert f"20 runs of tactile-rl explore in {root}: {len(finished)} done" in out
    assert out.count(" done in ") == 20 - len(finished)
    for name, status in finished.items():  # not run again
        assert (cells / f"{name}.json").read_text() == status
        assert (root / "runs" / name / "last.pt").stat().st_mtime_ns == kept[name]
    summary = json.loads((root / "summary.json").read_text())
    assert summary["done"] == 20 and not summary["failed"]
    assert all(r["episodes_run"] == 2 for r in summary["runs"])


LONG = ["--grid", "episodes=1500", "--grid", "checkpoint_every=50", "--seeds", "0-3",
        "--workers", "2"]
"""4 cells of a few seconds each (about 2 s unloaded), on 2 local processes."""


def states(cells: Path) -> dict[str, str]:
    """Each cell's recorded state (a status file is replaced atomically, read whole)."""
    return {p.stem: json.loads(p.read_text())["state"] for p in cells.glob("*.json")}


@pytest.mark.slow
def test_ctrl_c_stops_the_sweep_at_once_and_a_rerun_completes_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """SIGINT to the sweep's process group (a terminal's Ctrl-C) while 2 of 4 long cells run:
    exit 130 within 5 s, no traceback, no third cell started, the 2 recorded as interrupted;
    the rerun resumes them and gives the same table and run folders as a sweep never
    interrupted."""
    whole = tmp_path / "whole"
    assert sweep(*LONG, "--sweep-dir", str(whole)) == 0
    capsys.readouterr()
    root = tmp_path / "cut"
    argv = [sys.executable, "-m", "tactile_rl.trainers.cli", "sweep", *LONG, "--sweep-dir",
            str(root)]
    process = subprocess.Popen(  # Ctrl-C restored: a background shell starts it ignored
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    cells = root / "cells"
    deadline = time.monotonic() + 120
    while True:  # both first cells running, past their first checkpoint
        running = [n for n, state in states(cells).items() if state == "running"]
        if len(running) == 2 and all((root / "runs" / n / "last.pt").is_file()
                                     for n in running):
            break
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.02)
    signalled = time.monotonic()
    os.killpg(process.pid, signal.SIGINT)
    out, err = process.communicate(timeout=30)
    took = time.monotonic() - signalled
    assert process.returncode == 130, (out, err)
    assert took < 5.0, f"the sweep took {took:.1f} s to stop"
    assert "Traceback" not in out + err
    assert err.strip() == "tactile-rl sweep: interrupted (Ctrl-C)"
    assert states(cells) == dict.fromkeys(running, "interrupted")  # no other cell started
    assert sorted(p.stem for p in (root / "logs").glob("*.log")) == sorted(running)
    summary = json.loads((root / "summary.json").read_text())
    assert sorted(summary["interrupted"]) == sorted(running) and not summary["failed"]
    assert "2 run(s) stopped" in out and "2 not started" in out
    assert sweep(*LONG, "--sweep-dir", str(root)) == 0  # the rerun, in this process
    assert "0 done, 2 to resume from last.pt, 2 to start" in capsys.readouterr().out
    def rows(path: Path) -> list[dict[str, str]]:  # the interrupted cells took 2 attempts
        return [{k: v for k, v in row.items() if k != "attempts"} for row in figures(path)]

    assert rows(root / "summary.csv") == rows(whole / "summary.csv")
    assert folder_files(root / "runs") == folder_files(whole / "runs")


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance of 2 CPUs for this module's Ray tests (start-up takes seconds)."""
    ray = pytest.importorskip("ray", reason="the optional extra is not installed: pip "
                                            "install 'tactile-rl[ray]' (make install does)")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_local_and_ray_sweeps_write_identical_run_folders(tmp_path: Path, ray_instance,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    """A 2 x 3-seed chain-walk sweep on the local executor (in this process; a pool runs the
    same function) and on the local Ray instance's two worker processes."""
    grid = ["--grid", "inskills=2,4", *TINY, "--seeds", "0-2"]
    assert sweep(*grid, "--workers", "1", "--sweep-dir", str(tmp_path / "local")) == 0
    assert sweep(*grid, "--ray", "--sweep-dir", str(tmp_path / "ray")) == 0
    out = capsys.readouterr().out
    assert "on this process" in out and "on a local Ray instance" in out
    local, on_ray = (folder_files(tmp_path / name / "runs") for name in ("local", "ray"))
    assert len(local) == 6 * 5  # config, metrics, checkpoint-1.pt, checkpoint-2.pt, last.pt
    assert local == on_ray
    assert (figures(tmp_path / "local" / "summary.csv")
            == figures(tmp_path / "ray" / "summary.csv"))


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_ray_executor_returns_each_unit_and_its_error(ray_instance) -> None:
    executor = RayExecutor()
    assert sorted(executor.imap(abs, [-1, -2, 3])) == [(0, 1), (1, 2), (2, 3)]
    outcomes = dict(executor.imap(int, ["1", "x"], errors=True))
    assert outcomes[0] == 1
    assert "ValueError: invalid literal for int()" in outcomes[1].error  # type: ignore[union-attr]


def test_a_sweep_of_another_env_plots_full_coverage_by_default():
    from tactile_rl.trainers.sweep import default_figure

    assert default_figure("explore", [("inskills", ["4", "7"])]) == "coverage_episode"
    assert default_figure("explore", [("env", ["gym:FrozenLake-v1"])]) == "full_coverage_episode"
    assert default_figure("exploit", [("env", ["gym:FrozenLake-v1"])]) == "task_success"
