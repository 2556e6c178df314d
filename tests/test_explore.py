"""Exploration runs: exact resume, safe checkpoints, and the CLI smoke runs."""

from __future__ import annotations

import dataclasses
import importlib
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tactile_rl.agent import AgentConfig
from tactile_rl.trainers.checkpoint import (
    CheckpointError,
    load_checkpoint,
    records,
    save_checkpoint,
)
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.run import RunFolderError
from tactile_rl.trainers.run_config import RunConfig


def flat_tensors(tree, prefix=""):
    if isinstance(tree, torch.Tensor):
        yield prefix, tree
    elif isinstance(tree, dict):
        for key, value in tree.items():
            yield from flat_tensors(value, f"{prefix}/{key}")


def test_resume_is_bit_exact(tmp_path):
    config = RunConfig(episodes=30, seed=7, checkpoint_every=5, agent=AgentConfig(k=4))
    explore(config, tmp_path / "straight")
    explore(RunConfig(episodes=15, seed=7, checkpoint_every=5, agent=AgentConfig(k=4)),
            tmp_path / "split")
    explore(config, tmp_path / "split", resume=True)
    straight = load_checkpoint(tmp_path / "straight" / "last.pt")
    split = load_checkpoint(tmp_path / "split" / "last.pt")
    tensors_a, tensors_b = dict(flat_tensors(straight)), dict(flat_tensors(split))
    assert tensors_a.keys() == tensors_b.keys() and len(tensors_a) > 10
    for key, value in tensors_a.items():
        assert torch.equal(value, tensors_b[key]), key
    assert straight["agent"]["_extra_state"]["generators"] == \
        split["agent"]["_extra_state"]["generators"]
    assert ((tmp_path / "straight" / "metrics.csv").read_text()
            == (tmp_path / "split" / "metrics.csv").read_text())


def test_resume_drops_metrics_rows_written_after_the_checkpoint(tmp_path):
    config = RunConfig(episodes=12, seed=1, checkpoint_every=5)
    explore(config, tmp_path / "a")
    run = tmp_path / "b"
    explore(RunConfig(episodes=7, seed=1, checkpoint_every=5), run)  # last.pt at episode 7
    save_checkpoint(run / "last.pt", load_checkpoint(run / "checkpoint-5.pt"))  # killed at 7
    explore(config, run, resume=True)
    assert (tmp_path / "a" / "metrics.csv").read_text() == (run / "metrics.csv").read_text()


def test_an_existing_run_is_not_overwritten_and_a_foreign_config_not_resumed(tmp_path):
    explore(RunConfig(episodes=2), tmp_path)
    with pytest.raises(FileExistsError, match="--resume"):
        explore(RunConfig(episodes=2), tmp_path)
    with pytest.raises(RunFolderError, match=r"another configuration: seed \(--seed/--seeds\) "
                                             r"is 0 in the run, 9 now"):
        explore(RunConfig(episodes=4, seed=9), tmp_path, resume=True)


def test_truncated_and_corrupted_checkpoints_give_clear_errors(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", {"x": torch.arange(1000)})
    data = path.read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupted"):
        load_checkpoint(tmp_path / "truncated.pt")
    for seed in range(20):  # random bytes, seeded: every one is a foreign file, not a crash
        garbage = torch.randint(256, (2048,), generator=torch.Generator().manual_seed(seed))
        (tmp_path / "garbage.pt").write_bytes(bytes(garbage.to(torch.uint8).tolist()))
        with pytest.raises(CheckpointError, match="is not a tactile-rl checkpoint"):
            load_checkpoint(tmp_path / "garbage.pt")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def test_checkpoints_are_byte_deterministic_and_compress_losslessly(tmp_path):
    payload = {"p": torch.zeros(5, 14, 36, dtype=torch.float64), "k": 5, "names": ["tap"],
               "rng": {"state": 2**100 + 7}}
    payload["p"][0, 3, 2] = 0.25
    plain = save_checkpoint(tmp_path / "a.pt", payload)
    again = save_checkpoint(tmp_path / "sub" / "b.pt", payload)
    assert plain.read_bytes() == again.read_bytes()  # the file name does not enter the bytes
    small = save_checkpoint(tmp_path / "c.pt", payload, compress=True)
    assert small.stat().st_size < plain.stat().st_size / 5
    assert small.read_bytes() == save_checkpoint(tmp_path / "d.pt", payload,
                                                 compress=True).read_bytes()
    assert records(small) == records(plain)  # the same torch.save bytes inside
    loaded = load_checkpoint(small)
    assert torch.equal(loaded["p"], payload["p"]) and loaded["rng"] == payload["rng"]


class RunsCode:
    """Unpickling this would call os.system: a checkpoint must never do that."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_checkpoint_that_would_run_code_is_refused(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "evil.pt"
    torch.save({"format_version": 1, "payload": RunsCode(marker)}, path)
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(path)
    assert not marker.exists()


def test_the_write_is_atomic(tmp_path, monkeypatch):
    path = save_checkpoint(tmp_path / "last.pt", {"v": torch.tensor(1)})

    def broken_save(*args, **kwargs):
        raise KeyboardInterrupt  # the run is killed mid-write

    monkeypatch.setattr(torch, "save", broken_save)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, {"v": torch.tensor(2)})
    assert int(load_checkpoint(path)["v"]) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tactile_rl.trainers.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})


@pytest.mark.slow
def test_cli_explore_and_resume_smoke(tmp_path, tactile_rl_here):
    run = tmp_path / "run"
    done = cli("explore", "--episodes", "3", "--run-dir", str(run), "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads((run / "config.json").read_text())["agent"]["k"] == 4
    again = tactile_rl_here("explore", "--episodes", "5", "--run-dir", str(run), "--quiet",
                            "--resume", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert len((run / "metrics.csv").read_text().splitlines()) == 6


def test_cli_rejects_a_bad_field_by_name(tmp_path, tactile_rl_here):
    done = tactile_rl_here("explore", "--episodes", "3", "--w-p", "1.5", "--run-dir",
                           str(tmp_path / "r"), cwd=tmp_path)
    assert done.returncode == 2 and "w_p must be in (0, 1]" in done.stderr
    done = tactile_rl_here("explore", "--p-stay", "1.5", "--run-dir", str(tmp_path / "r"),
                           cwd=tmp_path)
    assert done.returncode == 2 and "p_stay" in done.stderr


@pytest.mark.parametrize("figure", ["fig3", "fig4"])
def test_cli_figures_quick(tmp_path, figure, tactile_rl_here):
    done = tactile_rl_here("reproduce", figure, "--quick", "--out", str(tmp_path / "out"),
                           "--run-dir", str(tmp_path / "run"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / f"{figure}.png").stat().st_size > 1000
    data = json.loads((tmp_path / "out" / f"{figure}.json").read_text())
    assert data["run"] == str(tmp_path / "run")
    drawn = drawn_figure(figure, data, tmp_path / "again.png")
    drawn.canvas.draw()
    for ax in drawn.axes:  # whole episodes and states on the axes
        assert all(tick == int(tick) for tick in ax.get_xticks()), ax.get_title()
    if figure == "fig3":  # module labels upright and readable; the x-labels apart
        labels = [t for ax in drawn.axes for t in ax.texts]
        assert all(t.get_rotation() == 0 and t.get_fontsize() >= 7 for t in labels)
        boxes = [ax.xaxis.label.get_window_extent() for ax in drawn.axes
                 if ax.get_xlabel()]
        assert len(boxes) == 5 and not any(a.overlaps(b) for a, b in
                                           itertools.combinations(boxes, 2))
        assert drawn.legends[0].get_texts()[0].get_text().startswith("greedy")


def drawn_figure(figure: str, data: dict, path: Path):
    """The matplotlib figure ``reproduce FIGURE`` draws from ``data`` (left open)."""
    module = importlib.import_module(f"tactile_rl.trainers.experiments.{figure}")
    kept = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(module.plt, "close", kept.append)
        module.plot(data, path)
    return kept[0]


def test_a_gymnasium_env_explores_and_resumes_bit_exactly(tmp_path):
    pytest.importorskip("gymnasium", reason="the [gym] extra is not installed")
    config = RunConfig(env="gym:FrozenLake-v1", episodes=8, seed=3, checkpoint_every=4,
                       agent=AgentConfig(k=4))
    agent = explore(config, tmp_path / "straight", quiet=True)
    assert agent.n_states == 16 and agent.layout.n_primitives == 4
    explore(dataclasses.replace(config, episodes=4), tmp_path / "split", quiet=True)
    explore(config, tmp_path / "split", resume=True, quiet=True)
    assert ((tmp_path / "straight" / "metrics.csv").read_text()
            == (tmp_path / "split" / "metrics.csv").read_text())
    straight = load_checkpoint(tmp_path / "straight" / "last.pt")
    split = load_checkpoint(tmp_path / "split" / "last.pt")
    for key, value in dict(flat_tensors(straight)).items():
        assert torch.equal(value, dict(flat_tensors(split))[key]), key


def test_an_unknown_env_names_the_choices():
    with pytest.raises(ValueError, match="gym:<ID>"):
        RunConfig(env="cartpole")
