"""Run folders: what every training command (``explore``, ``exploit``) does around its episodes.

A run folder holds::

    config.json              what the run is (rewritten atomically)
    metrics.csv              one row per episode (rewritten atomically on resume)
    checkpoint-<episode>.pt  every --checkpoint-every episodes; the last --keep-checkpoints kept
    last.pt                  the latest checkpoint, the one --resume continues from
    .lock                    the writer's lock and PID

The rules, written once here:

- **One writer.** :func:`open_run` takes an OS file lock (``filelock``'s, an ``flock``) on
  ``.lock`` for as long as the run lasts; the kernel releases it when the process ends,
  however it ends, so a stale lock of a killed run never blocks a resume. A second writer
  fails at once with the holder's PID.
- **Nothing is overwritten.** A folder that already holds a run is refused unless
  ``--resume``; a path that is a file is refused by name.
- **Resume checks before it changes anything.** The checkpoint must be of the command's own
  kind (:func:`checkpoint_kind`), its configuration equal to the one asked for (a difference
  is named field by field), its episode not past ``--episodes``, and ``metrics.csv`` must
  hold every episode up to it (a missing or malformed row is named). Then the rows after the
  checkpoint are dropped by writing the kept rows aside and moving them into place.
- **Checkpoints** are atomic (:func:`tactile_rl.trainers.checkpoint.save_checkpoint`); only
  the newest ``keep`` periodic ones stay, with ``last.pt``.
- **Ctrl-C** ends the run with :class:`RunInterrupted`, whose message says where the run is
  checkpointed and gives the exact command that resumes it (:func:`resume_command`).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import re
import shlex
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactile_rl.atomic import write_text_atomically
from tactile_rl.trainers.cli_parser import CommandParser

LOCK_FILE = ".lock"
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.csv"
LAST_FILE = "last.pt"
RUN_FILES = (CONFIG_FILE, METRICS_FILE, LAST_FILE)
EXIT_INTERRUPTED = 130
"""The exit status after Ctrl-C (128 + SIGINT), as shells report it."""

AGENT_SEED_OFFSET = 1_000_003
"""An exploration agent's decision stream: seeded ``seed + AGENT_SEED_OFFSET``."""
ABSTRACTOR_SEED_OFFSET = 2_000_003
"""A learned abstractor's initialisation (k-means, autoencoder): seeded
``seed + ABSTRACTOR_SEED_OFFSET``."""
TASK_WORLD_SEED_OFFSET = 7919
"""A task's world (``exploit``): ``seed + TASK_WORLD_SEED_OFFSET``, apart from the agent's."""

EXPLORATION, EXPLOITATION, SKILL_SET = "exploration run", "exploitation run", "released skill set"
KINDS = (EXPLORATION, EXPLOITATION, SKILL_SET)


class RunFolderError(ValueError):
    """A run folder that cannot be used as asked (the message says why, in one line)."""


class RunLockedError(RunFolderError):
    """Another process writes the run folder."""


# ---- checkpoint kinds -----------------------------------------------------------------------
def checkpoint_kind(data: dict[str, Any]) -> str | None:
    """What a loaded checkpoint is: an exploration run's (``explore``), an exploitation run's
    (``exploit``), a released skill set (``reproduce pretrained``), or None (unknown). A run's
    checkpoint says so (``kind``); older files are known by their keys."""
    if data.get("kind") in KINDS and "agent" in data:
        return str(data["kind"])
    if "skill_set" in data and "config" in data and "agent" in data:
        return SKILL_SET
    if "exploit_config" in data and "agent" in data:
        return EXPLOITATION
    if "config" in data and "agent" in data and "world" in data:
        return EXPLORATION
    return None


def require_kind(data: dict[str, Any], path: Path | str, allowed: Sequence[str],
                 use: str) -> str:
    """The checkpoint's kind, if it is one of ``allowed``; else a one-line error.

    Args:
        data: the loaded checkpoint.
        path: where it was loaded from (named in the error).
        allowed: the kinds that fit.
        use: what it was passed for, e.g. ``"--skills"`` or ``"explore --resume"``.
    """
    kind = checkpoint_kind(data)
    if kind in allowed:
        assert kind is not None
        return kind
    what = f"an {kind}'s checkpoint" if kind in (EXPLORATION, EXPLOITATION) else (
        f"a {kind}" if kind else "not a checkpoint of any tactile-rl run")
    wanted = " or ".join(f"an {k}'s checkpoint" if k != SKILL_SET else f"a {k}"
                         for k in allowed)
    hint = {EXPLOITATION: " (a task run adds an exSkill; its skills are not a skill set)",
            SKILL_SET: " (a skill set keeps no world state, so it cannot be resumed; pass it "
                       "to `tactile-rl exploit --skills`)"}.get(kind or "", "")
    raise RunFolderError(f"{path} is {what}, but {use} needs {wanted}{hint}")


# ---- the folder and its lock ----------------------------------------------------------------
@dataclass(frozen=True)
class RunFolder:
    """The files of one run folder (see the module doc)."""

    path: Path

    @property
    def config(self) -> Path:
        return self.path / CONFIG_FILE

    @property
    def metrics(self) -> Path:
        return self.path / METRICS_FILE

    @property
    def last(self) -> Path:
        return self.path / LAST_FILE

    def checkpoint(self, episode: int) -> Path:
        return self.path / f"checkpoint-{episode}.pt"

    def periodic(self) -> list[tuple[int, Path]]:
        """The periodic checkpoints, oldest first."""
        found = []
        for path in self.path.glob("checkpoint-*.pt"):
            match = re.fullmatch(r"checkpoint-(\d+)\.pt", path.name)
            if match:
                found.append((int(match.group(1)), path))
        return sorted(found)

    def holds_run(self) -> bool:
        """Whether a run has written anything here (the lock file alone does not count)."""
        return any((self.path / name).exists() for name in RUN_FILES) or bool(self.periodic())


def _write_pid(fd: int) -> None:
    """Write this process's PID into the lock file just locked (``fd``, borrowed)."""
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)


def _holder(lock_file: Path) -> str:
    """The PID the lock's holder wrote (it writes it just after locking)."""
    for _ in range(20):
        try:
            text = lock_file.read_text().strip()
        except OSError:
            text = ""
        if text:
            return text
        time.sleep(0.01)
    return "unknown"


@contextlib.contextmanager
def run_lock(path: Path, option: str = "--run-dir") -> Iterator[None]:
    """Hold the run folder's lock for the ``with`` block (the folder is made if absent).

    The lock is ``filelock``'s OS file lock on ``.lock``, taken without waiting; its holder
    writes its PID there. A worker process forked while the lock is held does not hold it
    (``filelock`` closes the inherited descriptor in the child), so the lock ends with the
    ``with`` block, not with the workers. A folder this call made is removed again if the block
    fails before writing anything into it, and in a folder of the user's the lock file it made
    is removed (a refused or failed command leaves no run folder and no ``.lock`` behind). A
    folder that cannot be written is refused before anything is made.

    Raises:
        RunLockedError: another process holds it (its PID is named).
        RunFolderError: ``path`` exists and is not a folder.
    """
    from tactile_rl.trainers.options.output_folder import OutputFolderError, check_output_folder

    if path.exists() and not path.is_dir():
        raise RunFolderError(f"{option} {path} is a file, not a folder: choose a folder")
    try:  # a read-only place is refused before anything is made or locked
        check_output_folder(path, option)
    except OutputFolderError as error:
        raise RunFolderError(str(error)) from None
    made = not path.exists()
    made_parents = [parent for parent in path.parents if not parent.exists()]  # deepest first
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise RunFolderError(f"{option} {path}: cannot make the folder: "
                             f"{error.strerror or error}") from None
    from filelock import FileLock, Timeout  # here: the command line's options need no lock

    lock_file = path / LOCK_FILE
    had_lock = lock_file.exists()
    lock = FileLock(lock_file, timeout=0, thread_local=False, preserve_lock_file=True,
                    on_acquired=_write_pid)
    try:
        lock.acquire()
    except Timeout:
        raise RunLockedError(f"{option} {path} is in use by another run (PID "
                             f"{_holder(lock_file)}): wait for it to end, or choose "
                             f"another {option}") from None
    try:
        yield
    except BaseException:
        if made:
            _remove_if_only_lock(path)
            for parent in made_parents:  # e.g. ./runs, made for this run
                with contextlib.suppress(OSError):
                    parent.rmdir()  # only if empty
        elif not had_lock and not RunFolder(path).holds_run():
            lock_file.unlink(missing_ok=True)  # a refused command leaves the folder as it was
        raise
    finally:
        lock.release()


def _remove_if_only_lock(path: Path) -> None:
    """Remove the folder ``path`` if it holds nothing but its lock file (called with the lock
    still held, so no other run is using it; a run that opens it meanwhile keeps it)."""
    try:
        if [entry.name for entry in path.iterdir()] == [LOCK_FILE]:
            (path / LOCK_FILE).unlink()
            path.rmdir()
    except OSError:
        pass  # another run made a file in it: the folder is theirs now


@contextlib.contextmanager
def open_run(path: Path, *, resume: bool, option: str = "--run-dir") -> Iterator[RunFolder]:
    """The run folder, locked, checked for what is asked: a new run needs a folder that holds
    none; ``resume`` needs ``last.pt``."""
    with run_lock(path, option):
        folder = RunFolder(path)
        if resume and not folder.last.is_file():
            raise RunFolderError(f"{option} {path} holds no {LAST_FILE} to resume"
                                 + (" (the run wrote no checkpoint yet: run it again without "
                                    "--resume)" if folder.holds_run() else ""))
        if not resume and folder.holds_run():
            raise FileExistsError(f"{option} {path} already holds a run: pass --resume to "
                                  f"continue it, or choose another {option}")
        yield folder


# ---- config ----------------------------------------------------------------------------------
def write_config(folder: RunFolder, values: dict[str, Any]) -> None:
    write_text_atomically(folder.config, json.dumps(values, indent=2) + "\n")


def _flat(values: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(values, dict):
        flat: dict[str, Any] = {}
        for key, value in values.items():
            flat.update(_flat(value, f"{prefix}{key}."))
        return flat
    return {prefix[:-1]: list(values) if isinstance(values, tuple) else values}


OPTION_NAMES = {"agent.k": "--inskills", "inskills": "--inskills", "gym.id": "--env",
                "agents": "--seeds", "seed": "--seed/--seeds", "env": "--env",
                "gym.observation_key": "--observation-key",
                "gym.abstract_states": "--abstract-states"}
"""Fields whose option is not ``--<last part of the name>``."""


def option_of(field: str) -> str:
    """The command-line option of a (dotted) config field."""
    if field.startswith("gym.options."):
        return f"--env-option {field[len('gym.options.'):]}=..."
    return OPTION_NAMES.get(field, "--" + field.rpartition(".")[2].replace("_", "-"))


def config_differences(saved: dict[str, Any], wanted: dict[str, Any]) -> list[str]:
    """Each field that differs, as ``field (--option): saved in the run, wanted now``."""
    old, new = _flat(saved), _flat(wanted)
    return [f"{name} ({option_of(name)}) is {old.get(name)!r} in the run, {new.get(name)!r} now"
            for name in sorted(set(old) | set(new)) if old.get(name) != new.get(name)]


def check_same_config(folder: RunFolder, saved: dict[str, Any], wanted: dict[str, Any]) -> None:
    """Refuse to resume with another configuration, naming what differs."""
    differences = config_differences(saved, wanted)
    if differences:
        raise RunFolderError(f"{folder.last} was made with another configuration: "
                             f"{'; '.join(differences)}. Resume with the saved one "
                             f"({folder.config})")


def saved_episodes(path: Path) -> int | None:
    """The episodes the run in folder ``path`` was asked for (its ``config.json``), if any."""
    try:
        return int(json.loads((path / CONFIG_FILE).read_text())["episodes"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def check_budget(folder: RunFolder, checkpoint_episode: int, episodes: int) -> None:
    """Refuse ``--episodes`` below what the run has already done (and change nothing)."""
    if checkpoint_episode > episodes:
        raise RunFolderError(f"{folder.path} is already at episode {checkpoint_episode}, past "
                             f"--episodes {episodes}: nothing was changed (pass --episodes "
                             f"above {checkpoint_episode} to continue it, or leave it out)")


# ---- metrics ---------------------------------------------------------------------------------
def read_metrics(path: Path) -> list[dict[str, str]]:
    """The rows of a metrics CSV (none if it does not exist)."""
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def metrics_up_to(folder: RunFolder, episode: int, fields: Sequence[str],
                  per_episode: int = 1) -> list[dict[str, str]]:
    """The metrics rows of episodes 1..``episode``, checked against the checkpoint at
    ``episode``: every episode ``per_episode`` times (once per agent), in order, with the run's
    columns.

    Raises:
        RunFolderError: naming the first missing episode or malformed row.
    """
    where = f"{folder.metrics} does not match {folder.last} (episode {episode})"
    if not folder.metrics.is_file():
        if episode == 0:
            return []
        raise RunFolderError(f"{where}: the file is missing")
    with folder.metrics.open(newline="") as handle:
        reader = csv.DictReader(handle)
        if episode and list(reader.fieldnames or []) != list(fields):
            raise RunFolderError(f"{where}: its columns are not this run's")
        rows: list[dict[str, str]] = []
        for row in reader:
            if len(rows) == episode * per_episode:
                break
            line = reader.line_num
            expected = len(rows) // per_episode + 1
            if None in row or None in row.values():
                raise RunFolderError(f"{where}: line {line} is malformed (episode {expected} "
                                     f"expected)")
            if row["episode"] != str(expected):
                raise RunFolderError(f"{where}: episode {expected} is missing (line {line} "
                                     f"is episode {row['episode']!r})")
            rows.append(row)
    if len(rows) < episode * per_episode:
        done = len(rows) // per_episode
        missing = (f"episode {episode}" if done + 1 == episode
                   else f"episodes {done + 1}-{episode}")
        raise RunFolderError(f"{where}: {missing} missing")
    return rows


class MetricsLog:
    """``metrics.csv`` for one run: the kept rows written aside and moved into place, then
    one row appended (and flushed) per episode.

    Args:
        folder: the run folder.
        fields: the columns.
        rows: the rows kept from before (a resume's, checked by :func:`metrics_up_to`).
    """

    def __init__(self, folder: RunFolder, fields: Sequence[str],
                 rows: Iterable[dict[str, Any]] = ()) -> None:
        self.fields = list(fields)
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=self.fields)
        writer.writeheader()
        writer.writerows(rows)
        write_text_atomically(folder.metrics, text.getvalue())
        self._handle = folder.metrics.open("a", newline="")
        self._writer = csv.DictWriter(self._handle, fieldnames=self.fields)

    def append(self, row: dict[str, Any]) -> None:
        self._writer.writerow(row)
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()

    def __enter__(self) -> MetricsLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---- checkpoints -----------------------------------------------------------------------------
def save_run_checkpoint(folder: RunFolder, payload: dict[str, Any], episode: int, *,
                        periodic: bool, keep: int) -> None:
    """Write ``last.pt`` (and, if ``periodic``, ``checkpoint-<episode>.pt``), then delete
    all but the newest ``keep`` periodic checkpoints."""
    from tactile_rl.trainers.checkpoint import save_checkpoint

    save_checkpoint(folder.last, payload)  # first: a kill between the two leaves it resumable
    if periodic and keep > 0:
        save_checkpoint(folder.checkpoint(episode), payload)
    periodic_files = folder.periodic()
    for _, path in periodic_files[: max(len(periodic_files) - keep, 0)]:
        path.unlink(missing_ok=True)


def check_keep(keep: int) -> int:
    if keep < 0:
        raise RunFolderError(f"--keep-checkpoints must be >= 0, got {keep}")
    return keep


# ---- stopping and resuming -------------------------------------------------------------------
def resume_hint(folder_path: Path, checkpoint_episode: int | None, remedy: str | None,
                resume: str | None) -> list[str]:
    """The closing lines of a stopped run's message: where it is checkpointed and how to go
    on (``remedy``: what to do first, e.g. "Let the motors cool down"; None: nothing)."""
    if checkpoint_episode is None:
        again = "run the same command again (without --resume)."
        return ["No checkpoint was written yet, so there is nothing to resume: "
                + (f"{remedy.lower()}, then {again}" if remedy else again)]
    return [f"The run is checkpointed at episode {checkpoint_episode} "
            f"({folder_path / LAST_FILE}); the episodes after it run again on resume. "
            + (f"{remedy}, then resume with:" if remedy else "Resume with:"),
            "  " + (resume or "the same command with --resume")]


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run; ``last.pt`` holds ``checkpoint_episode`` (None: nothing yet).

    A ``KeyboardInterrupt`` still, so code that lets Ctrl-C through keeps doing so.
    """

    def __init__(self, episode: int, folder_path: Path, checkpoint_episode: int | None) -> None:
        self.episode, self.folder_path = episode, folder_path
        self.checkpoint_episode = checkpoint_episode
        super().__init__(self.describe())

    def describe(self, resume: str | None = None) -> str:
        return "\n".join([f"interrupted (Ctrl-C) in episode {self.episode}; the episode is "
                          f"dropped.",
                          *resume_hint(self.folder_path, self.checkpoint_episode, None,
                                       resume)])


def resume_command(command: str, parser: CommandParser, args: argparse.Namespace,
                   run_dir: Path) -> str:
    """The ``tactile-rl COMMAND`` line that resumes the run ``args`` describe: every option of
    ``parser`` (the command's) given, not at its default, again, ``--run-dir`` made explicit,
    and ``--resume``."""
    words = ["tactile-rl", command]
    for action in parser.options:
        if not action.option_strings or action.dest in ("help", "resume", "run_dir"):
            continue
        value = getattr(args, action.dest, None)
        if value is None or value is False or value == action.default:
            continue
        flag = action.option_strings[-1]
        if value is True:
            words.append(flag)
        elif isinstance(value, (list, tuple)):
            words += [flag, *map(str, value)]
        else:
            words += [flag, str(value)]
    return shlex.join([*words, "--run-dir", str(run_dir), "--resume"])
