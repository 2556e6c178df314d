"""The command line answers at once: its parser is built from light modules only, so no
``--help`` and no argument error imports torch (nor TorchRL, MuJoCo, numba or NumPy), with no
cache of any kind; and the configs import without torch."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tactile_rl.trainers import cli
from tactile_rl.trainers.locations import RELEASED_SKILLS, cache_dir, resolve_skills
from tactile_rl.trainers.reproduce import FIGURES

ROOT = Path(__file__).parents[1]
HEAVY = ("torch", "torchrl", "tensordict", "mujoco", "numba", "numpy", "scipy", "serial",
         "matplotlib")
CHECK = f"""
import sys
from tactile_rl.trainers.cli import main
try:
    main(sys.argv[1:])
except SystemExit as done:
    heavy = sorted(m for m in {HEAVY!r} if m in sys.modules)
    print("HEAVY", heavy, "EXIT", done.code, file=sys.stderr)
"""

RETURNED = f"""
import sys
from tactile_rl.trainers.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as done:
    code = done.code
heavy = sorted(m for m in {HEAVY!r} if m in sys.modules)
print("HEAVY", heavy, "EXIT", code, file=sys.stderr)
"""
"""As :data:`CHECK`, for a refusal that ``main`` returns (2) rather than exits with."""


def plain_environment() -> dict[str, str]:
    """The environment without what ``cli.main`` sets (an earlier in-process test ran it)."""
    return {key: value for key, value in os.environ.items()
            if key not in ("RL_LOGGING_LEVEL", "TORCHRL_CONSOLE_STREAM")}


def python(code: str, *args: str, cache: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = {**plain_environment(), "PYTHONPATH": str(ROOT), "TACTILE_RL_CACHE": str(cache)}
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def every_command() -> list[list[str]]:
    return [[]] + [[name] for name in cli.SUBCOMMANDS] + [
        ["reproduce", figure] for figure in FIGURES]


@pytest.mark.parametrize("argv", every_command(), ids=lambda argv: "-".join(argv) or "top")
def test_help_imports_nothing_heavy(argv, tmp_path):
    done = python(CHECK, *argv, "--help", cache=tmp_path / "cache", cwd=tmp_path)
    assert "HEAVY [] EXIT 0" in done.stderr, done.stderr
    assert done.stdout.startswith(f"usage: {' '.join(['tactile-rl', *argv])} ")
    assert not (tmp_path / "cache").exists()  # nothing cached


def test_argument_errors_import_nothing_heavy(tmp_path):
    wrong = python(CHECK, "explore", "--inskills", "x", cache=tmp_path, cwd=tmp_path)
    assert "HEAVY [] EXIT 2" in wrong.stderr
    assert "argument --inskills: invalid int value: 'x'" in wrong.stderr
    both = python(CHECK, "demo", "--chain-walk", "--random-walk", cache=tmp_path, cwd=tmp_path)
    assert "HEAVY [] EXIT 2" in both.stderr  # the exclusive group is the parser's own
    assert "argument --random-walk: not allowed with argument --chain-walk" in both.stderr
    figure = python(CHECK, "reproduce", "fig12", "--agents", "nobody", cache=tmp_path,
                    cwd=tmp_path)
    assert "HEAVY [] EXIT 2" in figure.stderr and "invalid choice: 'nobody'" in figure.stderr
    unknown = python(CHECK, "no-such-command", cache=tmp_path, cwd=tmp_path)
    assert "HEAVY [] EXIT 2" in unknown.stderr


def test_every_parser_and_every_config_builds_without_torch(tmp_path):
    code = f"""
import sys
from tactile_rl.trainers import cli
cli.build_parser()  # every subcommand, every figure
from tactile_rl.agent.config import AgentConfig
from tactile_rl.config import ModelConfig
from tactile_rl.envs.chain_walk_config import ChainWalkConfig
from tactile_rl.envs.finger_world_config import FingerWorldConfig
from tactile_rl.envs.hardware.link import HardwareLink
for config in (AgentConfig, ModelConfig, ChainWalkConfig, FingerWorldConfig, HardwareLink):
    config()
print(sorted(m for m in {HEAVY!r} if m in sys.modules))
"""
    done = python(code, cache=tmp_path, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "[]\n"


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


@pytest.mark.parametrize("argv", [
    ["cluster", "--recordings", ".", "--sample-rate", "100", "--channels", "all",
     "--window-s", "0", "--k", "2"],
    ["sweep", "--seeds", "5-1"], ["sweep", "--grid", "progress=max,bogus"],
    ["sweep", "--command", "exploit", "--grid", "episodes=x"],
    ["explore", "--gamma", "1.5"], ["reproduce", "fig11", "--k", "0"],
    ["calibrate", "--serial", "x", "--output", "c.json", "--udp", "nohost"]],
    ids=lambda argv: "-".join(argv[:3]))
def test_refused_values_import_nothing_heavy(argv, tmp_path):
    """Values the configs or the sweep's grid refuse are refused once the line has parsed,
    before anything loads (their messages: tests/test_bad_input.py; their timing:
    benchmarks/cli.py)."""
    done = python(RETURNED, *argv, cache=tmp_path / "cache", cwd=tmp_path)
    assert "HEAVY [] EXIT 2" in done.stderr, done.stderr
