"""How fast the command line answers: ``--help`` and argument errors, target < 0.3 s each.

Each command runs as a user runs it (``tactile-rl ...`` in a fresh process, from a folder
outside the checkout, with an empty cache folder: nothing is cached, the parser is built from
the light options modules every time). Every form is timed ``--repeats`` times and its median
reported, beside ``python -c pass`` (the interpreter's own start-up).

Run: ``python benchmarks/cli.py [--repeats 3] [--json PATH | --no-json]``; it exits 1 if any
median is 0.3 s or more. The figures also go to ``benchmarks/results/cli.json``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from record import BenchmarkRecord, add_json_options

TACTILE_RL = Path(sys.executable).with_name("tactile-rl")
FORMS = [["--help"], ["explore", "--help"], ["exploit", "--help"], ["demo", "--help"],
         ["sweep", "--help"], ["emulate", "--help"], ["calibrate", "--help"],
         ["cluster", "--help"], ["reproduce", "--help"], ["reproduce", "fig3", "--help"],
         ["reproduce", "fig12", "--help"], ["explore", "--inskills", "x"],
         ["exploit", "--task", "nothing"], ["explore", "--no-such-option"],
         ["reproduce", "fig5", "--bogus"], ["no-such-command"]]
LIMIT_S = 0.3


def timed(argv: list[str], env: dict[str, str], cwd: str) -> float:
    start = time.perf_counter()
    subprocess.run(argv, env=env, cwd=cwd, capture_output=True, check=False)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    add_json_options(parser)
    args = parser.parse_args()
    record = BenchmarkRecord("cli", args)
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "XDG_CACHE_HOME": str(Path(tmp) / "cache")}
        env.pop("TACTILE_RL_CACHE", None)
        baseline = statistics.median(timed([sys.executable, "-c", "pass"], env, tmp)
                                     for _ in range(args.repeats))
        print(f"python -c pass: {baseline:.2f} s")
        record.add("python -c pass", baseline, "s")
        slow = 0
        for form in FORMS:
            median = statistics.median(timed([str(TACTILE_RL), *form], env, tmp)
                                       for _ in range(args.repeats))
            slow += median >= LIMIT_S
            print(f"tactile-rl {' '.join(form):<32} {median:.2f} s")
            record.add(f"tactile-rl {' '.join(form)}", median, "s", ("<", LIMIT_S))
    print(f"{len(FORMS) - slow} of {len(FORMS)} forms under {LIMIT_S:.1f} s")
    record.write()
    return 1 if slow else 0


if __name__ == "__main__":
    sys.exit(main())
