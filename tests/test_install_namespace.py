"""The installed names cannot collide with a user's own packages.

``envs/`` and ``trainers/`` install as ``tactile_rl.envs`` and ``tactile_rl.trainers``
(setuptools' package-dir mapping in pyproject.toml), and the released skill sets ship inside
the wheel. Many RL projects have an ``envs/`` or ``trainers/`` package of their own: run from
such a folder, a script must still get ours under our names and theirs under theirs, with the
editable install (``make install``) and with a wheel.
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import textwrap
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# What a user's script does: their own packages, then our Python API tour's first steps.
USER_SCRIPT = textwrap.dedent("""
    import envs, trainers
    assert envs.OWNER == "user" and trainers.OWNER == "user", (envs, trainers)

    from tactile_rl.abstractors import EqualDivision
    from tactile_rl.agent import AgentConfig, CuriousAgent
    from tactile_rl.envs.chain_walk import ChainWalk
    from tactile_rl.trainers.locations import RELEASED_SKILLS
    import tactile_rl.envs, tactile_rl.trainers

    agent = CuriousAgent(20, 2, AgentConfig(k=4), EqualDivision(4), seeds=0,
                         learn_key="state")
    world = ChainWalk(seeds=[1])
    for _ in range(3):
        agent.run_episode(world)
    print("envs", tactile_rl.envs.__file__)
    print("trainers", tactile_rl.trainers.__file__)
    print("skills", sorted(p.name for p in RELEASED_SKILLS.glob("*.pt")))
    print("q", tuple(agent.q.shape))
""")


def user_project(tmp_path: Path) -> Path:
    """A folder holding an unrelated ``envs/`` and ``trainers/`` package."""
    project = tmp_path / "user-project"
    for name in ("envs", "trainers"):
        (project / name).mkdir(parents=True)
        (project / name / "__init__.py").write_text('OWNER = "user"\n')
    (project / "tour.py").write_text(USER_SCRIPT)
    return project


def run_tour(python: str, project: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([python, "tour.py"], cwd=project, env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return dict(line.split(" ", 1) for line in done.stdout.splitlines())


def test_the_editable_install_keeps_a_users_envs_and_trainers_apart(tmp_path):
    found = run_tour(sys.executable, user_project(tmp_path))
    assert Path(found["envs"]).resolve() == ROOT / "envs" / "__init__.py"
    assert Path(found["trainers"]).resolve() == ROOT / "trainers" / "__init__.py"
    assert "'chain-walk-k4.pt'" in found["skills"] and "'finger-paper.pt'" in found["skills"]
    assert found["q"].startswith("(1, ")


@pytest.mark.slow
def test_a_wheel_installs_one_top_level_package_and_runs_from_a_users_folder(tmp_path):
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                    "--no-build-isolation", "--wheel-dir", str(wheels), str(ROOT)],
                   check=True, capture_output=True, timeout=300)
    (wheel,) = wheels.glob("tactile_rl-*.whl")

    # A fresh venv that sees this interpreter's packages (torch and the rest) but not the
    # editable install: its site folders are listed in a .pth file, which adds them to
    # sys.path without running the editable install's own .pth hook.
    target = tmp_path / "venv"
    venv.create(target, with_pip=False)
    (purelib,) = target.glob("lib/python*/site-packages")
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    deps += [p for p in sys.path if p.endswith("site-packages") and p not in deps]
    (purelib / "zz_dependencies.pth").write_text("\n".join(deps) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--target", str(purelib), str(wheel)], check=True, capture_output=True,
                   timeout=300)

    with zipfile.ZipFile(wheel) as archive:
        top_level = {name.split("/")[0] for name in archive.namelist()}
    assert {name for name in top_level if not name.endswith(".dist-info")} == {"tactile_rl"}
    found = run_tour(str(target / "bin" / "python"), user_project(tmp_path))
    assert Path(found["envs"]).is_relative_to(purelib / "tactile_rl" / "envs")
    assert Path(found["trainers"]).is_relative_to(purelib / "tactile_rl" / "trainers")
    assert "'finger-coarse-textile.pt'" in found["skills"]

    # The released skill set, found inside the wheel, loads into a task run.
    project = user_project(tmp_path / "again")
    done = subprocess.run(
        [str(target / "bin" / "python"), "-m", "tactile_rl.trainers.cli", "exploit",
         "--skills", "chain-walk-k4", "--task", "chain-goal", "--episodes", "2",
         "--run-dir", "runs/goal"],
        cwd=project, capture_output=True, text=True, timeout=300,
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert done.returncode == 0, done.stderr
    assert (project / "runs" / "goal" / "last.pt").is_file()


def test_every_package_folder_is_in_pyproject_packages():
    """A new subpackage missing from pyproject's explicit ``packages`` installs nowhere in a
    wheel (the editable install hides it): every folder with an ``__init__.py`` is listed."""
    import tomllib

    root = Path(__file__).resolve().parents[1]
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = set()
    for folder, name in (("tactile_rl", "tactile_rl"), ("envs", "tactile_rl.envs"),
                         ("trainers", "tactile_rl.trainers")):
        for init in (root / folder).rglob("__init__.py"):
            parts = init.parent.relative_to(root / folder).parts
            found.add(".".join((name, *parts)))
    assert found - listed == set()
    assert "tactile_rl.trainers.tasks" in found  # the walk sees the subpackages
