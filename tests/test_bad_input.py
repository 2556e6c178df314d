"""The fault suite: inputs people get wrong, each run through the real command line.

One row of :data:`CASES` per case. Each runs ``python -m tactile_rl.trainers.cli ARGV`` in a
fresh process, in a folder of its own (the row's files made there first), and checks:

- the exit status;
- stderr is one line, and it holds every substring the row names (the option as typed, the
  file, the value);
- no ``Traceback`` anywhere in stdout or stderr;
- with ``unchanged`` (the default), every file and folder under the row's folder is as it
  was: the same paths, the same SHA-256 of every file (nothing made, nothing half-written).

Adding a row: ``Case(name, argv, status, says, ...)``. In ``argv`` and ``says``, ``{tmp}``
is the row's folder (the cwd of the command) and ``{ro}`` a folder in it that the command
cannot write (``read_only=True``; see :func:`read_only_runner`) or that fills up
(``full=True``: a 16 kB tmpfs); ``files`` makes what the row needs in ``{tmp}`` before it
runs (a function of the folder). The timing of the
parser-level refusals is measured in ``benchmarks/cli.py``, not here.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from tactile_rl.trainers.checkpoint import save_checkpoint


@dataclass(frozen=True)
class Case:
    """One bad input and what the command line must answer."""

    name: str
    argv: tuple[str, ...]
    """The words after ``tactile-rl`` (``{tmp}``, ``{ro}`` replaced)."""
    status: int
    """The exit status."""
    says: tuple[str, ...]
    """Substrings of the one line on stderr (``{tmp}``, ``{ro}`` replaced)."""
    files: Callable[[Path], None] | None = None
    """Makes the row's input files in its folder."""
    unchanged: bool = True
    """Every file and folder under the row's folder is as it was."""
    read_only: bool = False
    """``{ro}`` is a folder the command cannot write."""
    full: bool = False
    """``{ro}`` is a folder on a file system of 16 kB (a disk that fills while it runs)."""


# ---- the rows' input files -------------------------------------------------------------------
RATE_HZ = 100.0
CLUSTER = ("cluster", "--recordings", "{tmp}/recs", "--sample-rate", "100", "--channels",
           "all", "--window-s", "0.1", "--k", "2", "--out", "{tmp}/out")


def recording_lines(hz: tuple[float, float], phase: float, samples: int = 40) -> list[str]:
    """A CSV recording of two channels, sinusoids of ``hz`` at :data:`RATE_HZ`, a header
    first."""
    lines = ["ch0,ch1"]
    for n in range(samples):
        t = n / RATE_HZ
        lines.append(",".join(f"{math.sin(2 * math.pi * f * t + phase):.6f}" for f in hz))
    return lines


def recordings(root: Path, *, bad: Callable[[list[str]], list[str]] | None = None,
               comment: str | None = None) -> None:
    """Six recordings, three ``tap`` and three ``slide``; ``bad`` rewrites the lines of
    ``slide/r2.csv``, ``comment`` is put at the top of it."""
    for label in ("tap", "slide"):
        for r in range(3):
            path = root / "recs" / label / f"r{r}.csv"
            path.parent.mkdir(parents=True, exist_ok=True)
            lines = recording_lines((10.0, 20.0) if label == "tap" else (30.0, 40.0), 0.3 * r)
            if (label, r) == ("slide", 2):
                lines = bad(lines) if bad else lines
                lines = ([comment] if comment else []) + lines
            path.write_text("\n".join(lines) + "\n")


def with_value(line: int, column: int, value: str) -> Callable[[list[str]], list[str]]:
    """Lines with the cell at (1-based file ``line``, ``column``) replaced by ``value``."""
    def rewrite(lines: list[str]) -> list[str]:
        cells = lines[line - 1].split(",")
        cells[column] = value
        return [*lines[:line - 1], ",".join(cells), *lines[line:]]
    return rewrite


def constant_channel(lines: list[str]) -> list[str]:
    return [lines[0], *(f"{line.split(',')[0]},0.25" for line in lines[1:])]


def labels_file(root: Path) -> None:
    recordings(root)
    names = [f"{label}/r{r}" for label in ("tap", "slide") for r in range(3)]
    (root / "labels.csv").write_text(
        "\n".join([*(f"{n},{n.split('/')[0]}" for n in names), "tap/r9,tap", "slide/x,slide"])
        + "\n")


def a_file(root: Path) -> None:
    recordings(root)
    (root / "afile").write_text("not a folder\n")


def notes(root: Path) -> None:
    (root / "notes.txt").write_text("my notes on the run\n")


def truncated_run(root: Path) -> None:
    """A run folder whose last.pt was cut short, beside intact periodic checkpoints."""
    run = root / "run"
    for episode in (10, 20):
        save_checkpoint(run / f"checkpoint-{episode}.pt", {"episode": episode})
    last = save_checkpoint(run / "last.pt", {"episode": 20, "pad": list(range(300))})
    last.write_bytes(last.read_bytes()[:300])


def a_read_only_run(root: Path) -> None:
    """A chain-walk run of one episode in the folder that becomes read-only."""
    from tactile_rl.trainers.cli import main

    assert main(["explore", "--episodes", "1", "--quiet", "--run-dir",
                 str(root / "readonly" / "run")]) == 0


def a_folder_of_the_users(root: Path) -> None:
    (root / "mine").mkdir()
    (root / "mine" / "notes.txt").write_text("not a run\n")


# ---- the rows ----------------------------------------------------------------------------------
CASES = [
    # run folders (explore, exploit): refused before any work, nothing left behind
    Case("explore --run-dir in a read-only folder", ("explore", "--quick", "--run-dir",
                                                     "{ro}/run"), 2,
         ("--run-dir {ro}/run", "cannot write there"), read_only=True),
    Case("explore --resume of a run in a read-only folder",
         ("explore", "--episodes", "2", "--run-dir", "{ro}/run", "--resume"), 2,
         ("--run-dir {ro}/run", "cannot write there"), a_read_only_run, read_only=True),
    Case("exploit --run-dir in a read-only folder", ("exploit", "--run-dir", "{ro}/task"), 2,
         ("--run-dir {ro}/task", "cannot write there"), read_only=True),
    Case("explore --resume on a folder of the user's (no .lock left behind)",
         ("explore", "--run-dir", "{tmp}/mine", "--resume"), 2,
         ("--run-dir {tmp}/mine holds no last.pt to resume",), a_folder_of_the_users),
    Case("explore --episodes 0", ("explore", "--episodes", "0"), 2,
         ("--episodes must be >= 1, got 0",)),
    Case("explore --seeds 5-1", ("explore", "--seeds", "5-1"), 2, ("--seeds", "'5-1'")),
    Case("explore --env gym:Pendulum-v1 (continuous actions)",
         ("explore", "--env", "gym:Pendulum-v1"), 2,
         ("--env gym:Pendulum-v1", "only Discrete actions")),
    Case("exploit --task env-reward without an env", ("exploit", "--task", "env-reward"), 2,
         ("--task env-reward needs --env",)),
    Case("exploit --task env-reward --env chain-walk (no reward of its own)",
         ("exploit", "--task", "env-reward", "--env", "chain-walk"), 2,
         ("--env chain-walk: --task env-reward learns a gym:<ID> env's own reward",)),
    Case("exploit --task env-reward with a chain-walk skill set",
         ("exploit", "--task", "env-reward", "--skills", "chain-walk-k4"), 2,
         ("--skills: --task env-reward learns a gym:<ID> env's own reward",)),
    Case("explore --logger wandb without its package", ("explore", "--logger", "wandb"), 2,
         ("--logger wandb needs the wandb package",)),
    Case("exploit --env on a task with its own env",
         ("exploit", "--task", "chain-goal", "--env", "gym:FrozenLake-v1"), 2,
         ("--env is for --task env-reward",)),
    # recordings (tactile-rl cluster): refused, naming the file and the line
    Case("cluster: one NaN sample", CLUSTER, 2,
         ("{tmp}/recs/slide/r2.csv", "line 12, column 1", "'nan' is not a finite number"),
         functools.partial(recordings, bad=with_value(12, 1, "nan"))),
    Case("cluster: an infinity", CLUSTER, 2,
         ("{tmp}/recs/slide/r2.csv", "line 3, column 0", "'inf'"),
         functools.partial(recordings, bad=with_value(3, 0, "inf"))),
    Case("cluster: an empty cell", CLUSTER, 2,
         ("{tmp}/recs/slide/r2.csv", "line 5 is not all numbers"),
         functools.partial(recordings, bad=with_value(5, 1, ""))),
    Case("cluster: an empty channel", CLUSTER, 2,
         ("--channels", "slide/r2", "channel 1 is empty"),
         functools.partial(recordings, bad=constant_channel)),
    Case("cluster: a recording at another rate", CLUSTER, 2,
         ("--sample-rate 100", "slide/r2", "sample_rate_hz=200"),
         functools.partial(recordings, comment="# sample_rate_hz=200")),
    Case("cluster: mixed channel counts", CLUSTER, 2,
         ("--recordings {tmp}/recs", "different channel counts"),
         functools.partial(recordings, bad=lambda lines: [line + ",1" for line in lines])),
    Case("cluster: --labels naming recordings that do not exist",
         (*CLUSTER, "--labels", "{tmp}/labels.csv"), 2,
         ("--labels {tmp}/labels.csv", "2 of its entries name no recording",
          "slide/x, tap/r9"), labels_file),
    # output folders, before any work
    Case("cluster --out FILE", (*CLUSTER[:-1], "{tmp}/afile"), 2,
         ("--out {tmp}/afile is a file, not a folder",), a_file),
    Case("reproduce fig4 --out FILE", ("reproduce", "fig4", "--quick", "--out", "{tmp}/afile"),
         2, ("tactile-rl reproduce fig4: error: --out {tmp}/afile is a file, not a folder",),
         a_file),
    Case("reproduce fig4 --out under a file",
         ("reproduce", "fig4", "--quick", "--out", "{tmp}/afile/figs"), 2,
         ("--out {tmp}/afile/figs: {tmp}/afile is a file, not a folder",), a_file),
    Case("reproduce fig9 --run-dir FILE",
         ("reproduce", "fig9", "--quick", "--run-dir", "{tmp}/afile"), 2,
         ("--run-dir {tmp}/afile is a file, not a folder",), a_file),
    Case("reproduce fig3 --run-dir to be made in a read-only folder",
         ("reproduce", "fig3", "--quick", "--run-dir", "{ro}/run"), 2,
         ("--run-dir {ro}/run: cannot write there",), read_only=True),
    Case("sweep --sweep-dir FILE", ("sweep", "--sweep-dir", "{tmp}/afile"), 2,
         ("--sweep-dir {tmp}/afile is a file, not a folder",), a_file),
    Case("reproduce finger-stages --out FOLDER",
         ("reproduce", "finger-stages", "--out", "{tmp}"), 2,
         ("--out {tmp} is a folder, not a file",)),
    Case("calibrate --output FOLDER", ("calibrate", "--serial", "loop://", "--output", "{tmp}"),
         2, ("--output {tmp} is a folder, not a file",)),
    Case("cluster --out read-only", (*CLUSTER[:-1], "{ro}"), 2,
         ("--out {ro}: cannot write there",), recordings, read_only=True),
    Case("reproduce fig4 --out in a read-only folder",
         ("reproduce", "fig4", "--quick", "--out", "{ro}/figs"), 2,
         ("--out {ro}/figs: cannot write there (its folder {ro} is not writable)",),
         read_only=True),
    Case("sweep --sweep-dir in a read-only folder", ("sweep", "--sweep-dir", "{ro}/sweep"), 2,
         ("--sweep-dir {ro}/sweep: cannot write there",), read_only=True),
    Case("calibrate --output in a read-only folder",
         ("calibrate", "--serial", "loop://", "--output", "{ro}/calibration.json"), 2,
         ("--output {ro}/calibration.json: cannot write there",), read_only=True),
    Case("cluster: the disk fills while it writes", (*CLUSTER[:-1], "{ro}/out"), 1,
         ("tactile-rl cluster: error: {ro}/out/", "No space left on device"), recordings,
         full=True),
    Case("explore: the disk fills at its first checkpoint",
         ("explore", "--episodes", "3", "--checkpoint-every", "1", "--quiet",
          "--run-dir", "{ro}/run"), 1,
         ("{ro}/run/", "No space left on device", "nothing was checkpointed yet"), full=True),
    # checkpoints
    Case("exploit --skills notes.txt", ("exploit", "--skills", "{tmp}/notes.txt"), 2,
         ("{tmp}/notes.txt is not a tactile-rl checkpoint",), notes, unchanged=False),
    Case("exploit --skills a truncated last.pt", ("exploit", "--skills", "{tmp}/run/last.pt"),
         2, ("{tmp}/run/last.pt is truncated or corrupted",
             "{tmp}/run/checkpoint-20.pt (copy it to {tmp}/run/last.pt to resume from episode "
             "20)"), truncated_run, unchanged=False),
    # refused by the parser, before torch loads (timed in benchmarks/cli.py)
    Case("cluster --k 0", (*CLUSTER[:-4], "--k", "0"), 2,
         ("argument --k: must be an integer >= 1, got 0",)),
    Case("cluster --window-s 0", (*CLUSTER[:7], "--window-s", "0", "--k", "2"), 2,
         ("argument --window-s: must be a positive number, got 0.0",)),
    Case("cluster --band reversed", (*CLUSTER, "--band", "40", "10"), 2,
         ("--band 40 10: LOW must be below HIGH",)),
    Case("cluster --channels x", (*CLUSTER[:5], "--channels", "x", *CLUSTER[7:]), 2,
         ("--channels must be 0-based column numbers or 'all', got x",)),
    Case("sweep --seeds 5-1", ("sweep", "--seeds", "5-1"), 2,
         ("argument --seeds", "the range 5-1 runs backwards")),
    Case("sweep --seeds x", ("sweep", "--seeds", "0,x"), 2, ("argument --seeds", "'x'")),
    Case("sweep --workers 0", ("sweep", "--workers", "0"), 2,
         ("argument --workers: must be an integer >= 1, got 0",)),
    Case("sweep: a grid key that is no option", ("sweep", "--grid", "w_qq=0.1"), 2,
         ("--grid w_qq=0.1: tactile-rl explore has no option --w-qq",)),
    Case("sweep: a grid value of the wrong type", ("sweep", "--grid", "inskills=4,x"), 2,
         ("--grid inskills=x", "argument --inskills: invalid int value: 'x'")),
    Case("sweep: a grid value out of its config's range", ("sweep", "--grid", "w_q=0.1,2"), 2,
         ("--grid w_q=2", "--w-q 2.0: w_q must be in (0, 1], got 2.0")),
    Case("sweep: --grid progress=bogus", ("sweep", "--grid", "progress=max,bogus"), 2,
         ("--grid progress=bogus", "--progress bogus: progress must be one of")),
    Case("sweep: a grid flag that is not true or false",
         ("sweep", "--grid", "literal=maybe"), 2,
         ("--grid literal=maybe: --literal is a flag: give true or false",)),
    Case("sweep --command exploit: a bad grid value",
         ("sweep", "--command", "exploit", "--grid", "ex_skill_epsilon=x"), 2,
         ("--grid ex_skill_epsilon=x", "--ex-skill-epsilon")),
    Case("explore --gamma 1.5 (its config's check)", ("explore", "--gamma", "1.5"), 2,
         ("--gamma 1.5: gamma must be in [0, 1), got 1.5",)),
    Case("explore --progress bogus", ("explore", "--progress", "bogus"), 2,
         ("--progress bogus: progress must be one of",)),
    Case("reproduce fig5 --repeats 0", ("reproduce", "fig5", "--repeats", "0"), 2,
         ("tactile-rl reproduce fig5: error: argument --repeats: must be an integer >= 1",)),
    Case("reproduce fig4 --episodes 0", ("reproduce", "fig4", "--episodes", "0"), 2,
         ("argument --episodes: must be an integer >= 1, got 0",)),
    Case("reproduce fig11 --k 10 0", ("reproduce", "fig11", "--k", "10", "0"), 2,
         ("argument --k: must be an integer >= 1, got 0",)),
    Case("reproduce finger-skills --seeds -1",
         ("reproduce", "finger-skills", "--seeds", "0", "-1"), 2,
         ("argument --seeds: must be an integer >= 0, got -1",)),
    Case("reproduce fig12 --task-epsilon 2", ("reproduce", "fig12", "--task-epsilon", "2"), 2,
         ("argument --task-epsilon: must be in [0, 1], got 2.0",)),
    Case("reproduce chain-walk-study --progress bogus",
         ("reproduce", "chain-walk-study", "--progress", "bogus"), 2,
         ("argument --progress: invalid choice: 'bogus'",)),
    Case("reproduce gym-study --workers 0", ("reproduce", "fig5", "--workers", "0"), 2,
         ("argument --workers: must be an integer >= 1, got 0",)),
    Case("calibrate --settle-s 0",
         ("calibrate", "--serial", "loop://", "--output", "c.json", "--settle-s", "0"), 2,
         ("argument --settle-s: must be a positive number, got 0.0",)),
    Case("calibrate --udp without a port",
         ("calibrate", "--serial", "loop://", "--output", "c.json", "--udp", "localhost"), 2,
         ("--udp must be HOST:PORT, got 'localhost'",)),
    Case("demo --steps 0", ("demo", "--random-walk", "--steps", "0"), 2,
         ("argument --steps: must be an integer >= 1, got 0",)),
]


# ---- running a row -----------------------------------------------------------------------------
def snapshot(root: Path) -> dict[str, str]:
    """Every folder (``"dir"``) and file (its SHA-256) under ``root``, by relative path."""
    found = {}
    for path in sorted(root.rglob("*")):
        key = str(path.relative_to(root))
        found[key] = "dir" if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
    return found


@functools.cache
def read_only_runner() -> tuple[str, ...] | str:
    """How to run a command that cannot write ``{ro}``: the tests run as root, whom
    permission bits do not stop, so ``{ro}`` is bind-mounted read-only in a mount namespace
    of the command's own (``unshare -m``; root writes nothing to a read-only mount). The
    words before the command, or the reason it cannot be done here."""
    if shutil.which("unshare") is None:
        return "unshare (util-linux) is not installed"
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount --bind /tmp /tmp && "
                            "mount -o remount,bind,ro /tmp /tmp && ! touch /tmp/.probe"],
                           capture_output=True, text=True, check=False)
    if probe.returncode != 0:
        return f"a read-only bind mount is not permitted here: {probe.stderr.strip()[:120]}"
    return ("unshare", "-m", "sh", "-c",
            'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" "$0" && exec "$@"')


FULL_DISK = ("unshare", "-m", "sh", "-c", 'mount -t tmpfs -o size=16k tmpfs "$0" && exec "$@"')
"""A command whose ``{ro}`` is a tmpfs of 16 kB, in a mount namespace of its own."""


def command(case: Case, tmp: Path, ro: Path) -> list[str]:
    argv = [sys.executable, "-m", "tactile_rl.trainers.cli",
            *(word.format(tmp=tmp, ro=ro) for word in case.argv)]
    if case.full:
        if isinstance(read_only_runner(), str):
            pytest.skip(f"no way to fill a disk: {read_only_runner()}")
        return [*FULL_DISK, str(ro), *argv]
    if not case.read_only:
        return argv
    runner = read_only_runner()
    if isinstance(runner, str):
        pytest.skip(f"no way to make a folder unwritable: {runner}")
    return [*runner, str(ro), *argv]  # the folder is the script's $0, the command its $@


def run_case(case: Case, root: Path) -> tuple[int, str, str]:
    """Run the row in a folder under ``root`` and check it; returns (status, stdout,
    stderr). The user's cache (matplotlib's fonts) goes to another folder under ``root``."""
    tmp = root / "case"
    tmp.mkdir()
    ro = tmp / "readonly"
    if case.read_only or case.full:
        ro.mkdir()
    if case.files is not None:
        case.files(tmp)
    before = snapshot(tmp)
    env = {**os.environ, "XDG_CACHE_HOME": str(root / "user-cache")}
    done = subprocess.run(command(case, tmp, ro), capture_output=True, text=True, cwd=tmp,
                          env=env, timeout=120, check=False)
    said = [line for line in done.stderr.splitlines() if line.strip()]
    shown = f"stdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    assert "Traceback" not in done.stdout + done.stderr, shown
    assert done.returncode == case.status, shown
    assert len(said) == 1, shown
    for text in case.says:
        assert text.format(tmp=tmp, ro=ro) in said[0], shown
    if case.unchanged:
        assert snapshot(tmp) == before, "the command changed its folder"
    return done.returncode, done.stdout, done.stderr


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_gets_one_line_and_changes_nothing(case: Case, tmp_path: Path) -> None:
    run_case(case, tmp_path.resolve())


def test_the_rows_are_checked_against_a_good_input(tmp_path: Path) -> None:
    """The same recordings, without a fault, cluster (exit 0): the rows' refusals are caused
    by their faults, not by the inputs around them."""
    recordings(tmp_path)
    done = subprocess.run([sys.executable, "-m", "tactile_rl.trainers.cli",
                           *(w.format(tmp=tmp_path) for w in CLUSTER)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / "scores.json").is_file()
    assert "purity 1.000" in done.stdout


def test_exploit_takes_the_run_folder_users_type(tmp_path: Path) -> None:
    """``exploit --skills RUN_DIR``: the folder's last.pt (the row the table says works)."""
    def cli(*words: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "tactile_rl.trainers.cli", *words],
                              capture_output=True, text=True, cwd=tmp_path, timeout=120,
                              check=False)

    assert cli("explore", "--quick", "--quiet", "--run-dir", "run").returncode == 0
    done = cli("exploit", "--skills", "run", "--episodes", "2", "--quiet", "--run-dir", "task")
    assert done.returncode == 0, done.stderr
    assert "2 task episodes" in done.stdout
    saved = json.loads((tmp_path / "task" / "config.json").read_text())["skills"]
    assert saved == str((tmp_path / "run" / "last.pt").resolve())
