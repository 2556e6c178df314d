"""The command line answers at once: only the named subcommand is imported, its option table
comes from the cache, and the cached table parses and helps exactly as the real one."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tactile_rl.trainers import cli, cli_cache
from tactile_rl.trainers.locations import RELEASED_SKILLS, cache_dir, resolve_skills
from tactile_rl.trainers.reproduce import FIGURES

ROOT = Path(__file__).parents[1]
CHECK = """
import sys
from tactile_rl.trainers.cli import main
try:
    main(sys.argv[1:])
except SystemExit as done:
    heavy = sorted(m for m in ("torch", "torchrl", "mujoco", "numba") if m in sys.modules)
    print("HEAVY", heavy, "EXIT", done.code, file=sys.stderr)
"""


def plain_environment() -> dict[str, str]:
    """The environment without what ``cli.main`` sets (an earlier in-process test ran it)."""
    return {key: value for key, value in os.environ.items()
            if key not in ("RL_LOGGING_LEVEL", "TORCHRL_CONSOLE_STREAM")}


def python(code: str, *args: str, cache: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = {**plain_environment(), "PYTHONPATH": str(ROOT), "TACTILE_RL_CACHE": str(cache)}
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_help_and_argument_errors_import_nothing_heavy_once_cached(tmp_path):
    cache = tmp_path / "cache"
    first = python(CHECK, "explore", "--help", cache=cache, cwd=tmp_path)
    assert "'torch'" in first.stderr and "EXIT 0" in first.stderr  # the first builds it
    again = python(CHECK, "explore", "--help", cache=cache, cwd=tmp_path)
    assert "HEAVY [] EXIT 0" in again.stderr and again.stdout == first.stdout
    assert "--keep-checkpoints N" in again.stdout and "--w-p W_P" in again.stdout
    wrong = python(CHECK, "explore", "--inskills", "x", cache=cache, cwd=tmp_path)
    assert "HEAVY [] EXIT 2" in wrong.stderr
    assert "argument --inskills: invalid int value: 'x'" in wrong.stderr
    python(CHECK, "demo", "--help", cache=cache, cwd=tmp_path)  # builds demo's table
    both = python(CHECK, "demo", "--chain-walk", "--random-walk", cache=cache, cwd=tmp_path)
    assert "HEAVY [] EXIT 2" in both.stderr  # the cached table keeps the exclusive group
    assert "argument --random-walk: not allowed with argument --chain-walk" in both.stderr
    top = python(CHECK, "--help", cache=tmp_path / "empty", cwd=tmp_path)  # nothing cached
    assert "HEAVY [] EXIT 0" in top.stderr and "exploit" in top.stdout


def every_parser() -> list[list[str]]:
    return [[name] for name in cli.SUBCOMMANDS if name != "reproduce"] + [
        ["reproduce", figure] for figure in FIGURES]


@pytest.mark.parametrize("argv", every_parser(), ids="-".join)
def test_the_cached_table_is_the_real_parser(argv):
    real = cli.build_parser(argv)
    rebuilt = cli_cache.rebuild(cli_cache.describe(real))
    assert cli_cache.describe(rebuilt) == cli_cache.describe(real)

    def command_help(parser: argparse.ArgumentParser) -> str:
        node = parser
        for word in argv:
            node = next(a for a in node._actions
                        if isinstance(a, argparse._SubParsersAction)).choices[word]
        return node.format_help()

    assert command_help(rebuilt) == command_help(real)


def test_a_changed_source_file_makes_the_cache_stale(tmp_path, monkeypatch):
    monkeypatch.setenv("TACTILE_RL_CACHE", str(tmp_path))
    source = tmp_path / "module.py"
    source.write_text("x = 1\n")
    monkeypatch.setattr(cli_cache, "_sources",
                        lambda: {str(source): [source.stat().st_size,
                                               source.stat().st_mtime_ns]})
    cli_cache.save("calibrate", cli.build_parser(["calibrate"]))
    assert cli_cache.load("calibrate") is not None
    source.write_text("x = 22\n")
    assert cli_cache.load("calibrate") is None


@pytest.mark.slow  # two fresh interpreters importing torch and TorchRL
def test_torchrl_info_stays_off_stdout(tmp_path):
    code = ("from tactile_rl.trainers.cli import quiet_libraries\nquiet_libraries()\nimport torch\n"
            "from torchrl.data import LazyTensorStorage, ReplayBuffer\n"
            "buffer = ReplayBuffer(storage=LazyTensorStorage(10))\n"
            "buffer.extend(torch.zeros(3, 2))\nprint('done')\n")
    done = python(code, cache=tmp_path, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "done\n"  # no '[torchrl][INFO] Initialized LazyTensorStorage'
    loud = subprocess.run([sys.executable, "-c", code.replace("quiet_libraries()", "pass")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**plain_environment(), "PYTHONPATH": str(ROOT)})
    assert "LazyTensorStorage" in loud.stdout  # what it printed before


def test_things_are_found_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    released = RELEASED_SKILLS / "finger-paper.pt"
    for given in ("checkpoints/pretrained/finger-paper.pt", "finger-paper.pt", "finger-paper"):
        assert resolve_skills(Path(given)) == released and released.is_file()
    assert resolve_skills(Path("elsewhere/finger-paper.pt")) == Path("elsewhere/finger-paper.pt")
    monkeypatch.delenv("TACTILE_RL_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "tactile-rl"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir() == Path.home() / ".cache" / "tactile-rl"


def test_the_license_is_an_spdx_string():
    text = (ROOT / "pyproject.toml").read_text()  # (tomllib is not in Python 3.10)
    assert re.search(r'^license = "MIT"', text, re.M)  # a table is deprecated by setuptools
    assert not re.search(r"^license = \{", text, re.M)
    assert re.search(r'^requires = \["setuptools>=77"', text, re.M)  # SPDX strings from 77
