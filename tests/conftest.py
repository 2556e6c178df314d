"""What every test process shares: its own cache folder, one torch thread, and the fixtures
that several test files set up alike.

`make test` runs the suite on pytest-xdist workers (one process each). So that they cannot
meet, each process gets a cache folder of its own (``TACTILE_RL_CACHE``, set before any test
module imports the library, whose default cache folders are read at import), tests bind
only ports the system hands out, and write only under pytest's temporary folders.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

CACHE_KEY = pytest.StashKey[Path]()


def pytest_configure(config: pytest.Config) -> None:
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is None and config.getoption("dist", "no") != "no":
        return  # the xdist controller: its workers run the tests
    # A fresh cache per process: the tests neither read the user's cache
    # (~/.cache/tactile-rl or the user's TACTILE_RL_CACHE) nor write into it, and two
    # workers never write the same recording at once.
    cache = Path(tempfile.mkdtemp(prefix=f"tactile-rl-test-cache-{worker or 'main'}-"))
    config.stash[CACHE_KEY] = cache
    os.environ["TACTILE_RL_CACHE"] = str(cache)  # the tests' subprocesses inherit it
    # One intra-op thread, as the project's commands use (tactile_rl.threads): two workers
    # on two cores would otherwise each start a thread per core. Never set 2 explicitly
    # (see that module).
    import torch

    torch.set_num_threads(1)


def pytest_unconfigure(config: pytest.Config) -> None:
    cache = config.stash.get(CACHE_KEY, None)
    if cache is not None:
        shutil.rmtree(cache, ignore_errors=True)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The files with slow tests run first, each whole and in its own order: the longest tests
    then start while every worker is busy, rather than one worker running them alone at the
    end of the suite (every worker sorts the same collection alike, as xdist requires)."""
    slow_files = {item.nodeid.split("::")[0] for item in items
                  if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in slow_files)


@pytest.fixture(scope="session")
def recordings_cache() -> Path:
    """This process's folder of scripted finger recordings (keyed by surface, repetitions
    and seed, so tests that record the same movements share them): the folder the library
    uses by default, ``TACTILE_RL_CACHE/finger-recordings``."""
    from tactile_rl.trainers.locations import recordings_cache

    return recordings_cache()


QUICK_CALIBRATION_REPETITIONS = 3
"""Repetitions of each scripted movement in a quick finger world's calibration recording."""


@pytest.fixture
def quick_finger_world():
    """A factory of simulated finger worlds that take seconds to build: ``make(seed, **config)``
    gives a :class:`~tactile_rl.envs.finger_world.FingerWorld` whose calibration recording has
    3 repetitions of each scripted movement (its other settings the defaults or ``config``)."""
    from tactile_rl.envs.finger_world import FingerWorld
    from tactile_rl.envs.finger_world_config import FingerWorldConfig

    def make(seed: int = 0, **config):
        settings = {"calibration_repetitions": QUICK_CALIBRATION_REPETITIONS, **config}
        return FingerWorld(FingerWorldConfig(**settings), seed=seed)

    return make


@pytest.fixture
def free_udp_port() -> int:
    """A loopback UDP port that was free a moment ago (the system's choice, so parallel
    tests do not share one)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture
def tactile_rl_here(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):
    """``tactile-rl ARGS`` run in this process (``cwd``: the folder it runs in), as a
    :class:`subprocess.CompletedProcess` with its exit code and what it printed: the same
    checks as on a subprocess, without a fresh interpreter's seconds of imports. (Each
    command keeps at least one test that runs it as its own process.)"""
    from tactile_rl.trainers import cli

    def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
        capsys.readouterr()  # what the test printed before is not the command's
        with monkeypatch.context() as patch:
            if cwd is not None:
                patch.chdir(cwd)
            try:
                code = cli.main(list(args))
            except SystemExit as exit:  # argparse: --help and argument errors
                code = exit_code(exit)
        out, err = capsys.readouterr()
        return subprocess.CompletedProcess(["tactile-rl", *args], code, out, err)

    return run


def exit_code(exit: SystemExit) -> int:
    """The exit status a process ending with ``exit`` has (Python's rule: None is 0, an
    integer itself, anything else is printed to stderr and gives 1)."""
    if exit.code is None:
        return 0
    if isinstance(exit.code, int):
        return exit.code
    print(exit.code, file=sys.stderr)
    return 1

