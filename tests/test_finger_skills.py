"""`tactile-rl reproduce finger-skills`: a short two-seed study end to end, its JSON and PNG."""

import json

import pytest

from tactile_rl.trainers.cli import main


@pytest.mark.slow
def test_two_seed_study_writes_its_summary_and_figure_and_reuses_its_runs(tmp_path, capsys):
    args = ["reproduce", "finger-skills", "--episodes", "3", "--seeds", "0", "1",
            "--surfaces", "paper", "--calibration-repetitions", "2", "--progress", "per-state",
            "--root", str(tmp_path / "runs"), "--out", str(tmp_path / "fig")]
    assert main(args) == 0
    first = capsys.readouterr().out
    path = tmp_path / "fig" / "finger_skills-seeds0-1-progress-per-state.json"
    summary = json.loads(path.read_text())
    assert summary["seeds"] == [0, 1] and summary["runs"] == 2
    runs = [r for study in summary["studies"] for r in study["surfaces"]]
    assert [r["surface"] for r in runs] == ["paper", "paper"]
    for run in runs:
        # Takeover and the reward criterion are episodes of the run, or None (never held).
        for key in ("explorer_takeover_from", "rewards_below_r_x_from"):
            assert run[key] is None or 1 <= run[key] <= 3
        assert 0.0 <= run["explorer_share_1_20"] <= 1.0
        assert run["wall_time_s"] > 0
    assert summary["explorer_takeover_from"]["paper"] == [r["explorer_takeover_from"]
                                                          for r in runs]
    assert path.with_suffix(".png").stat().st_size > 5000
    assert "wall (s)" in first
    # A second call reuses the finished runs (not one file of them rewritten) and gives the
    # same summary.
    files = {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").rglob("*") if p.is_file()}
    assert main(args) == 0
    assert {p: p.stat().st_mtime_ns for p in files} == files
    again = json.loads(path.read_text())
    assert [r["wall_time_s"] for s in again["studies"] for r in s["surfaces"]] == [
        r["wall_time_s"] for r in runs]
    assert again["explorer_takeover_from"] == summary["explorer_takeover_from"]
    assert again["runs_with_inskill"] == summary["runs_with_inskill"]
