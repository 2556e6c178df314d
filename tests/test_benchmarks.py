"""The benchmark scripts still run against the code they time (a renamed method once broke
`benchmarks/update.py` unnoticed): each in a short form, its figures printed, no library INFO
line on stdout."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # each a fresh interpreter running a benchmark

ROOT = Path(__file__).resolve().parent.parent


def run_benchmark(script: str, *args: str) -> str:
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args],
                          capture_output=True, text=True, timeout=600, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    assert "[INFO]" not in done.stdout
    return done.stdout


def test_update_benchmark_times_every_part_of_the_update():
    out = run_benchmark("update.py", "--episodes", "4", "--warmup", "1")
    lines = [row for row in out.splitlines() if "between-episode update" in row]
    assert len(lines) == 2  # torch's default threads, then 1
    for line in lines:
        parts = {name: float(ms) for name, ms in re.findall(
            r"(between-episode update|model|abstractor|all modules) (\d+\.\d+) ms", line)}
        assert parts.keys() == {"between-episode update", "model", "abstractor", "all modules"}
        assert all(ms > 0 for ms in parts.values())
        # The parts were timed inside the whole update (medians, so with some slack).
        assert parts["model"] + parts["abstractor"] + parts["all modules"] <= (
            parts["between-episode update"] * 1.5)


def test_agent_benchmark_prints_its_rates():
    out = run_benchmark("agent.py", "--no-baseline", "--runs", "1")
    rates = [int(r) for r in re.findall(r"single agent, k = 4, chain walk: (\d+) episodes/s",
                                        out)]
    assert len(rates) == 2 and all(r > 0 for r in rates)


def test_fig5_parts_benchmark_times_parts_inside_the_episode():
    out = run_benchmark("fig5_parts.py", "--episodes", "3", "--agents", "3")
    rows = [line.split() for line in out.splitlines() if re.match(r"\s*\d+\s+\d+\s", line)]
    assert [(int(row[0]), int(row[1])) for row in rows] == [(4, 3), (7, 3), (10, 3), (10, 2)]
    for row in rows:
        total, solver, update, long_term, episode, steps = map(float, row[2:])
        assert min(solver, update, long_term, episode) > 0
        assert solver + update + episode <= total  # timed inside run_episode
        assert long_term <= update  # a part of the model update
        assert steps >= 1.0  # every module's policy is evaluated at least once
