"""One benchmark run's record: its measured figures (with units), the targets they are held
against and whether each is met, and the conditions it ran under, written as JSON to
``benchmarks/results/<script>.json`` for ``benchmarks/report.py`` to turn into
``docs/benchmarks.md``.

A script makes a :class:`BenchmarkRecord` before it measures anything (so that the load
average is the one before the run), adds each figure as it prints it, and writes the record
once it has finished: a run that fails leaves the previous file as it was. The file is written
atomically (``tactile_rl.atomic``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

from tactile_rl.atomic import write_bytes_atomically

BENCHMARKS = Path(__file__).resolve().parent
RESULTS = BENCHMARKS / "results"
ROOT = BENCHMARKS.parent
SIGNIFICANT_DIGITS = 4  # what a timing on a shared machine can claim; the rest is noise
RELATIONS = ("<=", "<", ">=", ">")

# Files whose uncommitted changes do not change what a benchmark measures: the record still
# names its commit as clean while they are being edited.
NOT_MEASURED = (":!docs", ":!tests", ":!benchmarks/results", ":!benchmarks/report.py",
                ":!*.md")


def add_json_options(parser: argparse.ArgumentParser) -> None:
    """``--json PATH`` (where the record goes) and ``--no-json`` (no record written)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--json", type=Path, metavar="PATH", default=None,
                       help="write the measured figures here (default: "
                            "benchmarks/results/<script>.json)")
    group.add_argument("--no-json", action="store_true",
                       help="only print the figures, write no JSON record")


def rounded(value: float) -> float:
    """``value`` to :data:`SIGNIFICANT_DIGITS` significant digits."""
    if value == 0 or not math.isfinite(value):
        return value
    return round(value, SIGNIFICANT_DIGITS - 1 - math.floor(math.log10(abs(value))))


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                              timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip()


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def conditions(arguments: list[str]) -> dict[str, object]:
    """What a run's figures depend on besides the code: when, which commit, the machine's load
    before it, the CPU, the thread count and the versions."""
    import torch  # the scripts that time torch have loaded it already

    commit = _git("rev-parse", "--short=12", "HEAD")
    changes = _git("status", "--porcelain", "--untracked-files=no", "--", ".", *NOT_MEASURED)
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "commit": commit,
        "uncommitted_changes": bool(changes) if changes is not None else None,
        "load_average": [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg")
        else None,
        "cpu_model": _cpu_model(),
        "cpus": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "python": platform.python_version(),
        "torch": _version("torch"),
        "arguments": arguments,
    }


class BenchmarkRecord:
    """The figures of one run of ``script`` (its file name without ``.py``)."""

    def __init__(self, script: str, options: argparse.Namespace | None = None) -> None:
        self.script = script
        self.path: Path | None = RESULTS / f"{script}.json"
        if options is not None:
            if options.no_json:
                self.path = None
            elif options.json is not None:
                self.path = options.json
        self.conditions = conditions(sys.argv[1:])
        self.figures: list[dict[str, object]] = []
        self._start = time.perf_counter()

    def add(self, name: str, value: float, unit: str, target: tuple[str, float] | None = None,
            note: str = "") -> None:
        """One measured figure; ``target`` is ``(relation, bound)`` in the figure's unit, e.g.
        ``("<=", 50)``, and whether it is met is decided here."""
        if any(figure["name"] == name for figure in self.figures):
            raise ValueError(f"figure {name!r} added twice")
        shown = value if isinstance(value, int) else rounded(float(value))
        figure: dict[str, object] = {"name": name, "value": shown, "unit": unit}
        if target is not None:
            relation, bound = target
            if relation not in RELATIONS:
                raise ValueError(f"target relation must be one of {RELATIONS}, got {relation!r}")
            met = {"<=": value <= bound, "<": value < bound, ">=": value >= bound,
                   ">": value > bound}[relation]
            figure["target"] = {"relation": relation, "value": bound}
            figure["met"] = bool(met)
        if note:
            figure["note"] = note
        self.figures.append(figure)

    def as_dict(self) -> dict[str, object]:
        return {"script": f"benchmarks/{self.script}.py", "conditions": self.conditions,
                "duration_s": rounded(time.perf_counter() - self._start),
                "figures": self.figures}

    def write(self) -> None:
        """Write the record (unless ``--no-json``), replacing the previous one atomically."""
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(self.as_dict(), indent=2, ensure_ascii=False) + "\n"
        write_bytes_atomically(self.path, text.encode())
        print(f"figures written to {self.path}", file=sys.stderr)
