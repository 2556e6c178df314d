"""Run folders (trainers/run.py): one writer, nothing overwritten, resume checked first,
checkpoints kept and named by kind, Ctrl-C with the resume command."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from tactile_rl.envs.chain_walk import ChainWalk
from tactile_rl.envs.finger_world import FingerWorld
from tactile_rl.trainers import cli
from tactile_rl.trainers.checkpoint import load_checkpoint, save_checkpoint
from tactile_rl.trainers.exploitation import ExploitConfig, exploit
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.locations import RELEASED_SKILLS
from tactile_rl.trainers.run import RunFolderError, read_metrics
from tactile_rl.trainers.run_config import RunConfig

ROOT = Path(__file__).parents[1]


def tactile_rl(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "tactile_rl.trainers.cli", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})


def snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())
            if p.is_file() and p.name != ".lock"}


def tensors(tree, prefix="") -> dict[str, torch.Tensor]:
    """Every tensor of a checkpoint by its path."""
    if isinstance(tree, torch.Tensor):
        return {prefix: tree}
    found: dict[str, torch.Tensor] = {}
    if isinstance(tree, dict):
        for key, value in tree.items():
            found.update(tensors(value, f"{prefix}/{key}"))
    return found


def episodes_of(folder: Path) -> list[int]:
    return [int(row["episode"]) for row in read_metrics(folder / "metrics.csv")]


@pytest.mark.slow
def test_a_second_writer_fails_at_once_naming_the_first_and_a_killed_run_resumes(
        tmp_path, tactile_rl_here):
    run = tmp_path / "D"
    first = tactile_rl("explore", "--episodes", "100000", "--seed", "0", "--checkpoint-every",
                       "5", "--quiet", "--run-dir", str(run), cwd=tmp_path)
    try:
        deadline = time.monotonic() + 240
        while not (run / "last.pt").exists():  # the first run is writing
            assert first.poll() is None and time.monotonic() < deadline, first.stderr
            time.sleep(0.2)
        # The second writer in this process: another process than the first all the same.
        second = tactile_rl_here("explore", "--episodes", "600", "--seed", "1", "--quiet",
                                 "--run-dir", str(run), cwd=tmp_path)
        assert second.returncode == 2
        assert f"is in use by another run (PID {first.pid})" in second.stderr
    finally:
        first.send_signal(signal.SIGKILL)  # killed: its lock file stays, naming it
        first.wait()
    assert (run / ".lock").read_text().strip() == str(first.pid)
    checkpoint = int(load_checkpoint(run / "last.pt")["episode"])
    config = RunConfig(episodes=checkpoint + 3, seed=0, checkpoint_every=5)
    explore(config, run, resume=True)  # the dead process's lock does not block it
    assert episodes_of(run) == list(range(1, checkpoint + 4))


def test_a_gap_in_the_metrics_is_refused_and_nothing_is_truncated(tmp_path):
    explore(RunConfig(episodes=10, seed=3, checkpoint_every=5), tmp_path)
    lines = (tmp_path / "metrics.csv").read_text().splitlines(keepends=True)
    (tmp_path / "metrics.csv").write_text("".join(lines[:5] + lines[6:]))  # episode 5 lost
    before = snapshot(tmp_path)
    with pytest.raises(RunFolderError, match=r"metrics.csv does not match .*last.pt \(episode "
                                             r"10\): episode 5 is missing"):
        explore(RunConfig(episodes=12, seed=3, checkpoint_every=5), tmp_path, resume=True)
    (tmp_path / "metrics.csv").write_text("".join(lines[:8]))  # 7 rows for a checkpoint at 10
    with pytest.raises(RunFolderError, match="episodes 8-10 missing"):
        explore(RunConfig(episodes=12, seed=3, checkpoint_every=5), tmp_path, resume=True)
    (tmp_path / "metrics.csv").write_text("".join(lines[:5] + lines[6:]))
    assert snapshot(tmp_path) == {**before, "metrics.csv": (
        (tmp_path / "metrics.csv").read_bytes(), (tmp_path / "metrics.csv").stat().st_mtime_ns)}


def test_the_metrics_are_rewritten_aside_and_moved_into_place(tmp_path, monkeypatch):
    explore(RunConfig(episodes=7, seed=1, checkpoint_every=5), tmp_path)
    save_checkpoint(tmp_path / "last.pt", load_checkpoint(tmp_path / "checkpoint-5.pt"))
    before = (tmp_path / "metrics.csv").read_bytes()

    def killed(*args, **kwargs):
        raise KeyboardInterrupt  # the resume is killed while it rewrites the metrics

    monkeypatch.setattr("tactile_rl.atomic.os.replace", killed)
    with pytest.raises(KeyboardInterrupt):
        explore(RunConfig(episodes=9, seed=1, checkpoint_every=5), tmp_path, resume=True)
    assert (tmp_path / "metrics.csv").read_bytes() == before  # all 7 rows, not truncated
    assert not list(tmp_path.glob(".metrics.csv.*"))


def test_a_resume_below_the_episodes_done_changes_nothing(tmp_path):
    explore(RunConfig(episodes=12, seed=2, checkpoint_every=4), tmp_path)
    before = snapshot(tmp_path)
    with pytest.raises(RunFolderError, match="already at episode 12, past --episodes 6: "
                                             "nothing was changed"):
        explore(RunConfig(episodes=6, seed=2, checkpoint_every=4), tmp_path, resume=True)
    assert snapshot(tmp_path) == before


def test_only_the_newest_checkpoints_are_kept(tmp_path):
    explore(RunConfig(episodes=12, seed=0, checkpoint_every=2), tmp_path / "a", keep=2)
    assert sorted(p.name for p in (tmp_path / "a").glob("*.pt")) == [
        "checkpoint-10.pt", "checkpoint-12.pt", "last.pt"]
    explore(RunConfig(episodes=4, seed=0, checkpoint_every=2), tmp_path / "b", keep=0)
    assert sorted(p.name for p in (tmp_path / "b").glob("*.pt")) == ["last.pt"]
    with pytest.raises(RunFolderError, match="--keep-checkpoints must be >= 0"):
        explore(RunConfig(episodes=4), tmp_path / "c", keep=-1)


@pytest.fixture(scope="module")
def skills(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("explored")
    explore(RunConfig(episodes=20, seed=2, checkpoint_every=20), run)
    return run


def test_exploit_refuses_an_existing_run_and_resumes_exactly(skills, tmp_path):
    before = snapshot(skills)
    config = ExploitConfig(episodes=8, seed=4, skills=str(skills / "last.pt"),
                           checkpoint_every=2)
    with pytest.raises(FileExistsError, match="already holds a run: pass --resume"):
        exploit(config, skills)  # the exploration run is left as it was
    assert snapshot(skills) == before
    straight = exploit(config, tmp_path / "straight")
    with pytest.raises(FileExistsError, match="already holds a run"):
        exploit(config, tmp_path / "straight")
    exploit(ExploitConfig(**{**config.__dict__, "episodes": 5}), tmp_path / "split")
    resumed = exploit(config, tmp_path / "split", resume=True)
    assert resumed == straight
    assert ((tmp_path / "split" / "metrics.csv").read_text()
            == (tmp_path / "straight" / "metrics.csv").read_text())
    a = load_checkpoint(tmp_path / "straight" / "last.pt")
    b = load_checkpoint(tmp_path / "split" / "last.pt")
    assert tensors(a).keys() == tensors(b).keys() and len(tensors(a)) > 10
    assert all(torch.equal(value, tensors(b)[key]) for key, value in tensors(a).items())
    with pytest.raises(RunFolderError, match=r"ex_skill_epsilon \(--ex-skill-epsilon\) is 0.1 "
                                             r"in the run, 0.3 now"):
        exploit(ExploitConfig(**{**config.__dict__, "ex_skill_epsilon": 0.3}),
                tmp_path / "split", resume=True)


def test_every_kind_of_checkpoint_is_refused_by_name_where_it_does_not_fit(skills, tmp_path):
    task = tmp_path / "task"
    exploit(ExploitConfig(episodes=2, skills=str(skills / "last.pt")), task)
    with pytest.raises(RunFolderError, match="is an exploitation run's checkpoint, but --skills "
                                             "needs a released skill set or an exploration"):
        exploit(ExploitConfig(episodes=2, skills=str(task / "last.pt")))
    with pytest.raises(RunFolderError, match="is an exploration run's checkpoint, but exploit "
                                             "--resume needs an exploitation run's"):
        exploit(ExploitConfig(episodes=30, skills=str(skills / "last.pt")), skills, resume=True)
    copied = tmp_path / "copied"
    copied.mkdir()
    shutil.copy(RELEASED_SKILLS / "chain-walk-k4.pt", copied / "last.pt")
    with pytest.raises(RunFolderError, match="is a released skill set, but explore --resume "
                                             "needs an exploration run's checkpoint"):
        explore(RunConfig(episodes=300), copied, resume=True)
    save_checkpoint(copied / "last.pt", {"weights": torch.zeros(2)})
    with pytest.raises(RunFolderError, match="not a checkpoint of any tactile-rl run"):
        explore(RunConfig(episodes=300), copied, resume=True)


def test_cli_errors_name_the_option(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert cli.main(["explore", "--episodes", "2", "--run-dir", str(tmp_path / "file")]) == 2
    assert f"--run-dir {tmp_path / 'file'} is a file, not a folder" in capsys.readouterr().err
    assert cli.main(["explore", "--inskills", "0", "--run-dir", str(tmp_path / "r")]) == 2
    assert "--inskills must be >= 1" in capsys.readouterr().err
    assert cli.main(["exploit", "--inskills", "-1", "--run-dir", str(tmp_path / "r")]) == 2
    assert "--inskills must be >= 0" in capsys.readouterr().err
    assert cli.main(["explore", "--episodes", "2", "--quiet", "--run-dir",
                     str(tmp_path / "short")]) == 0
    out = capsys.readouterr().out
    assert "the whole chain was not reached" in out and "never" not in out
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "--help"])
    help_text = capsys.readouterr().out
    assert "chain-walk-study" in help_text and "issue" not in help_text.lower()


def test_a_refused_command_leaves_no_run_folder_behind(tmp_path, capsys):
    run = tmp_path / "runs" / "new"
    assert cli.main(["explore", "--resume", "--run-dir", str(run)]) == 2
    assert f"--run-dir {run} holds no last.pt to resume" in capsys.readouterr().err
    assert not run.exists()  # made for the lock, removed with it
    assert cli.main(["exploit", "--skills", str(tmp_path / "nope.pt"), "--run-dir",
                     str(run)]) == 2
    assert "nope.pt" in capsys.readouterr().err and not run.exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    assert cli.main(["explore", "--resume", "--run-dir", str(mine)]) == 2
    assert mine.is_dir()  # a folder the user made is theirs


@pytest.mark.parametrize(("world", "options", "steps"), [
    (ChainWalk, ("--episodes", "6"), 25),
    (FingerWorld, ("--env", "finger-sim", "--quick", "--episodes", "3"), 20)])
def test_ctrl_c_gives_the_resume_command_on_every_env(world, options, steps, tmp_path, capsys,
                                                      monkeypatch):
    step = world.step
    calls = {"n": 0}

    def interrupted(self, action):
        calls["n"] += 1
        if calls["n"] == 2 * steps + 10:  # in episode 3
            raise KeyboardInterrupt
        return step(self, action)

    monkeypatch.setattr(world, "step", interrupted)
    run = tmp_path / "R"
    argv = ["explore", *options, "--checkpoint-every", "2", "--quiet", "--run-dir", str(run)]
    assert cli.main(argv) == 130
    message = capsys.readouterr().err
    assert "interrupted (Ctrl-C) in episode 3" in message and "Traceback" not in message
    assert f"checkpointed at episode 2 ({run / 'last.pt'})" in message
    assert "run again on resume. Resume with:" in message
    command = next(line.strip() for line in message.splitlines()
                   if line.strip().startswith("tactile-rl explore "))
    assert command.endswith(f"--run-dir {run} --resume")
    monkeypatch.setattr(world, "step", step)
    assert cli.main(command.split()[1:]) == 0
    assert episodes_of(run) == list(range(1, int(options[-1]) + 1))
