"""``tactile-rl reproduce env-reward``: its intervals by hand, and a quick run end to end."""

from __future__ import annotations

import json
import math
import statistics

import pytest

from tactile_rl.trainers.cli import main
from tactile_rl.trainers.experiments.env_reward_study import AGENTS, env_config, interval


def test_the_interval_is_students_t_over_the_seeds():
    mean, half = interval([1.0, 2.0, 3.0])
    # t(0.975, 2 degrees of freedom) = 4.302653 (tables); the sample deviation is 1
    assert mean == 2.0 and half == pytest.approx(4.302653 / math.sqrt(3), rel=1e-6)
    assert math.isnan(interval([5.0])[1])


def test_an_env_entry_carries_its_options():
    assert env_config("FrozenLake-v1,map_name=8x8,is_slippery=false") == (
        "FrozenLake-v1", {"map_name": "8x8", "is_slippery": False})


def test_a_quick_study_writes_its_table_from_its_runs(tmp_path, capsys):
    assert main(["reproduce", "env-reward", "--quick", "--workers", "1",
                 "--envs", "FrozenLake-v1,is_slippery=false", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "env-reward.json").read_text())
    env = data["envs"]["FrozenLake-v1,is_slippery=false"]
    assert len(env["runs"]) == 2 and (tmp_path / "env-reward.png").stat().st_size > 1000
    for label in AGENTS:
        per_seed = [statistics.fmean(run["rewards"][label][:3]) for run in env["runs"]]
        assert env["summary"][label]["first_3"]["mean"] == pytest.approx(
            statistics.fmean(per_seed))
        assert f"| FrozenLake-v1,is_slippery=false | {label} |" in out
    assert all(run["states_covered"] <= run["n_states"] == 16 for run in env["runs"])
