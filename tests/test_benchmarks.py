"""The benchmark scripts still run against the code they time (a renamed method once broke
`benchmarks/update.py` unnoticed): each in a short form, its figures printed, no library INFO
line on stdout; the JSON record it writes holds the figures it printed, and
`benchmarks/report.py` renders the records into the benchmarks page."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

# Each a fresh interpreter running a benchmark; on one worker, so that the module's update
# benchmark run (a shared fixture) is made once, not once per worker.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("benchmarks")]

ROOT = Path(__file__).resolve().parent.parent
UPDATE_ARGS = ("--episodes", "4", "--warmup", "1")


def run_benchmark(script: str, *args: str) -> str:
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args],
                          capture_output=True, text=True, timeout=600, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    assert "[INFO]" not in done.stdout
    return done.stdout


def run_report(results: Path, page: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(ROOT / "benchmarks" / "report.py"), "--results",
                           str(results), "--out", str(page)], capture_output=True, text=True,
                          timeout=60, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})


@pytest.fixture(scope="module")
def update_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """One short run of benchmarks/update.py: what it printed, and the folder of its record."""
    folder = tmp_path_factory.mktemp("results")
    out = run_benchmark("update.py", *UPDATE_ARGS, "--json", str(folder / "update.json"))
    return out, folder


def test_update_benchmark_times_every_part_of_the_update(update_run):
    out, folder = update_run
    lines = [row for row in out.splitlines() if "between-episode update" in row]
    assert len(lines) in (1, 2)  # torch's default threads, then 1 (once if the default is 1)
    figures = {f["name"]: f for f in json.loads((folder / "update.json").read_text())["figures"]}
    for line in lines:
        parts = {name: float(ms) for name, ms in re.findall(
            r"(between-episode update|model|abstractor|all modules|max) (\d+\.\d+) ms", line)}
        assert parts.keys() == {"between-episode update", "model", "abstractor", "all modules",
                                "max"}
        assert all(ms > 0 for ms in parts.values())
        # The parts were timed inside the whole update (medians, so with some slack).
        assert parts["model"] + parts["abstractor"] + parts["all modules"] <= (
            parts["between-episode update"] * 1.5)
        # The record holds the figures printed (to its 4 significant digits; printed to 0.01).
        threads = re.search(r"torch threads (\d+):", line).group(1)
        recorded = {printed: figures[f"threads {threads}: {name}"] for printed, name in (
            ("between-episode update", "between-episode update, median"),
            ("model", "of it the model update"), ("abstractor", "of it the abstractor (kmeans)"),
            ("all modules", "of it LSPI for all modules"),
            ("max", "between-episode update, max"))}
        for printed, figure in recorded.items():
            assert figure["unit"] == "ms"
            assert figure["value"] == pytest.approx(parts[printed], rel=1e-3, abs=0.0051)
        update = recorded["between-episode update"]
        assert update["target"] == {"relation": "<=", "value": 10}
        assert update["met"] is (update["value"] <= 10)
        assert "target" not in recorded["model"] and "met" not in recorded["model"]
    assert len(figures) == 5 * len(lines)


def test_a_record_names_the_conditions_of_its_run(update_run):
    out, folder = update_run
    conditions = json.loads((folder / "update.json").read_text())["conditions"]
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"],
                          capture_output=True, text=True, check=True).stdout.strip()
    assert conditions["commit"] == head
    assert conditions["arguments"] == [*UPDATE_ARGS, "--json", str(folder / "update.json")]
    assert len(conditions["load_average"]) == 3 and min(conditions["load_average"]) >= 0
    first_threads = re.search(r"torch threads (\d+):", out).group(1)  # torch's default first
    assert conditions["torch_threads"] == int(first_threads)
    assert conditions["cpus"] == os.cpu_count()
    assert conditions["python"] == ".".join(map(str, sys.version_info[:3]))
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", conditions["date"])


def test_the_report_shows_each_records_figures_and_names_what_is_not_measured(update_run,
                                                                              tmp_path):
    _, folder = update_run
    page = tmp_path / "benchmarks.md"
    done = run_report(folder, page)
    assert done.returncode == 0, done.stderr
    text = page.read_text()
    assert "generated by `python benchmarks/report.py`" in text
    record = json.loads((folder / "update.json").read_text())
    section = text.split("\n## Between-episode update on the simulated finger\n")[1]
    section = section.split("\n## ")[0]
    rows = [[cell.strip() for cell in line.split("|")[1:-1]] for line in section.splitlines()
            if line.startswith("| threads")]
    assert [row[0] for row in rows] == [f["name"] for f in record["figures"]]
    for row, figure in zip(rows, record["figures"], strict=True):
        assert float(row[1].replace(",", "")) == figure["value"]
        assert row[2] == figure["unit"]
        if "target" in figure:
            assert row[3] == "<= 10" and row[4] == ("yes" if figure["met"] else "**no**")
        else:
            assert row[3] == row[4] == ""
    conditions = record["conditions"]
    assert f"commit `{conditions['commit']}`" in section
    load = ", ".join(f"{x:.2f}" for x in conditions["load_average"])
    assert f"load average before the run {load}" in section
    # Every other benchmark is listed, as not measured, with its description.
    for script in ("lspi", "agent", "signal_pipeline", "finger_sim", "hardware", "cli", "fig5",
                   "fig5_parts", "sweep"):
        assert f"no `{folder}/{script}.json` when this page was generated" in text
        assert f"| [`{script}.py`](#" in text and f"`python benchmarks/{script}.py" in text


def test_the_report_refuses_a_file_that_is_not_a_record(tmp_path):
    (tmp_path / "lspi.json").write_text('{"figures": []}')
    page = tmp_path / "benchmarks.md"
    done = run_report(tmp_path, page)
    assert done.returncode == 1 and not page.exists()
    assert done.stderr.strip().splitlines() == [
        f"report.py: {tmp_path / 'lspi.json'}: not a benchmark record ('conditions')"]


def test_agent_benchmark_prints_its_rates(tmp_path):
    out = run_benchmark("agent.py", "--no-baseline", "--runs", "1", "--json",
                        str(tmp_path / "agent.json"))
    rates = [int(r) for r in re.findall(r"single agent, k = 4, chain walk: (\d+) episodes/s",
                                        out)]
    assert len(rates) in (1, 2) and all(r > 0 for r in rates)
    record = json.loads((tmp_path / "agent.json").read_text())
    recorded = [f for f in record["figures"] if f["name"].endswith("single agent, k = 4, wall "
                                                                   "clock")]
    assert len(recorded) == len(rates)
    for figure, rate in zip(recorded, rates, strict=True):  # printed to 1, recorded to 4 digits
        assert figure["value"] == pytest.approx(rate, rel=1e-3, abs=0.51)
    assert all(f["met"] is (f["value"] >= 1000) for f in recorded)


def test_foreign_env_benchmark_prints_its_figures(tmp_path):
    out = run_benchmark("foreign_env.py", "--steps", "64", "--runs", "1", "--json",
                        str(tmp_path / "foreign_env.json"))
    printed = dict(re.findall(r"^(.+): (\d+\.\d) us", out, re.MULTILINE))
    figures = {f["name"]: f for f in json.loads((tmp_path / "foreign_env.json").read_text())[
        "figures"]}
    assert printed.keys() == figures.keys() and len(printed) == 6
    for name, value in printed.items():
        # printed to 0.1 us, recorded to 4 significant digits
        assert float(value) > 0 and figures[name]["value"] == pytest.approx(
            float(value), rel=1e-3, abs=0.051)
    assert figures["world step, B = 1"]["target"] == {"relation": "<=", "value": 400.0}


def test_fig5_parts_benchmark_times_parts_inside_the_episode():
    out = run_benchmark("fig5_parts.py", "--episodes", "3", "--agents", "3", "--no-json")
    rows = [line.split() for line in out.splitlines() if re.match(r"\s*\d+\s+\d+\s", line)]
    assert [(int(row[0]), int(row[1])) for row in rows] == [(4, 3), (7, 3), (10, 3), (10, 2)]
    for row in rows:
        total, solver, update, long_term, episode, steps = map(float, row[2:])
        assert min(solver, update, long_term, episode) > 0
        assert solver + update + episode <= total  # timed inside run_episode
        assert long_term <= update  # a part of the model update
        assert steps >= 1.0  # every module's policy is evaluated at least once
