"""``tactile-rl reproduce exploration-study``: its baselines' behaviour, its measures by hand,
and a quick run end to end (resumed without rerunning a unit)."""

from __future__ import annotations

import json
import statistics

import pytest

from tactile_rl.trainers import run_loop
from tactile_rl.trainers.cli import main
from tactile_rl.trainers.experiments.exploration_study import (
    SCRATCH,
    agents,
    coverage_summary,
    run_config,
)
from tactile_rl.trainers.exploration import exploration_spec
from tactile_rl.trainers.units import UnitStore


def test_the_random_agent_draws_its_primitives_uniformly():
    agent, _ = agents(8, 1.0)["random"]
    done = run_loop.run(exploration_spec(run_config("chain-walk-20", agent, 0, 20)))
    counts = done.agent.model.counts.sum(dim=(-3, -1)).reshape(-1)[:2]  # per primitive
    assert float(counts.sum()) == 500
    assert abs(float(counts[0]) / 500 - 0.5) < 0.08  # 3.6 binomial deviations
    q = done.agent.q[:, done.agent.layout.explorer]
    assert float(q.abs().max()) == 0.0  # no reward, no optimism: every action ties


def test_the_coverage_measures_by_hand():
    runs = [{"covered": [2, 4, 4, 5]}, {"covered": [1, 2, 3, 4]}]
    summary = coverage_summary(runs, reachable=5)
    assert summary["mean"] == [1.5, 3.0, 3.5, 4.5]
    assert summary["episodes_to_full"] == [4, None] and summary["seeds_full"] == 1
    # the area: the mean covered fraction per seed, (2+4+4+5)/20 and (1+2+3+4)/20
    assert summary["auc"]["mean"] == pytest.approx((0.75 + 0.5) / 2)


def test_a_quick_study_runs_end_to_end_and_resumes(tmp_path, capsys):
    assert main(["reproduce", "exploration-study", "--quick", "--workers", "1",
                 "--out", str(tmp_path)]) == 0
    first = capsys.readouterr().out
    data = json.loads((tmp_path / "exploration-study.json").read_text())
    for name in ("exploration-study-coverage.png", "exploration-study-payoff.png"):
        assert (tmp_path / name).stat().st_size > 1000
    labels = list(agents(8, 1.0))
    chain, lake = data["envs"]["chain-walk-20"], data["envs"]["FrozenLake-8x8"]
    assert "payoff" not in chain and set(lake["payoff"]) == {*labels, *SCRATCH}
    store = UnitStore(tmp_path / "exploration-study.units", data["settings"], resume=True)
    for name, env in data["envs"].items():
        runs = {label: [store.load(f"{name}-{label}-seed{s}") for s in range(2)]
                for label in labels}
        union = {s for per_seed in runs.values() for run in per_seed for s in run["states"]}
        assert env["reachable"] == len(union) <= env["n_states"]
        for label, per_seed in runs.items():
            for run in per_seed:
                assert len(run["covered"]) == 4 and run["covered"][-1] == len(run["states"])
                assert run["covered"] == sorted(run["covered"])
            assert env["coverage"][label] == coverage_summary(per_seed, len(union))
            assert [data["units"][f"{name}-{label}-seed{s}"]["covered"] for s in range(2)] \
                == [run["covered"] for run in per_seed]
    per_seed = [statistics.fmean(data["units"][f"FrozenLake-8x8-count-bonus-seed{s}"]
                                 ["rewards"]) for s in range(2)]
    assert lake["payoff"]["count-bonus"]["first_10"]["mean"] == pytest.approx(
        statistics.fmean(per_seed))
    assert "| FrozenLake-v1 8x8 | curious-k4 |" in first and "|  | count-bonus |" in first
    assert main(["reproduce", "exploration-study", "--quick", "--workers", "1", "--resume",
                 "--out", str(tmp_path)]) == 0
    again = capsys.readouterr().out
    assert "exploration-study: 1/" not in again  # every unit was loaded
    assert json.loads((tmp_path / "exploration-study.json").read_text())["envs"] == data["envs"]
