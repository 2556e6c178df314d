"""How fast the command line answers: ``--help`` and argument errors, target < 0.3 s each;
values the parser refuses (a count of 0, a sweep's grid, a config's range), < 0.5 s each.

Each command runs as a user runs it (``tactile-rl ...`` in a fresh process, from a folder
outside the checkout, with an empty cache folder: nothing is cached, the parser is built from
the light options modules every time). Every form is timed ``--repeats`` times and its median
reported, beside ``python -c pass`` (the interpreter's own start-up).

Run: ``python benchmarks/cli.py [--repeats 3] [--json PATH | --no-json]``; it exits 1 if any
median misses its target. The figures also go to ``benchmarks/results/cli.json``.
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
REFUSALS = [["cluster", "--recordings", ".", "--sample-rate", "100", "--channels", "all",
             "--window-s", "0.5", "--k", "0"],
            ["cluster", "--recordings", ".", "--sample-rate", "100", "--channels", "all",
             "--window-s", "0", "--k", "2"],
            ["sweep", "--seeds", "5-1"], ["sweep", "--grid", "progress=bogus"],
            ["sweep", "--grid", "w_q=2"], ["sweep", "--workers", "0"],
            ["explore", "--gamma", "1.5"], ["reproduce", "fig5", "--repeats", "0"],
            ["reproduce", "chain-walk-study", "--progress", "bogus"],
            ["reproduce", "fig12", "--task-epsilon", "2"],
            ["calibrate", "--serial", "x", "--output", "c.json", "--settle-s", "0"],
            ["explore", "--episodes", "0"], ["explore", "--seeds", "5-1"],
            ["exploit", "--episodes", "0"], ["exploit", "--task", "env-reward"],
            ["explore", "--env", "gym:FrozenLake-v1", "--n-states", "30"]]
"""Values refused by the parser (the configs' own checks, a sweep's grid), before torch
loads: target < 0.5 s each (issue 27; tests/test_bad_input.py checks what they say)."""
REFUSAL_LIMIT_S = 0.5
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
        for forms, limit in ((FORMS, LIMIT_S), (REFUSALS, REFUSAL_LIMIT_S)):
            for form in forms:
                median = statistics.median(timed([str(TACTILE_RL), *form], env, tmp)
                                           for _ in range(args.repeats))
                slow += median >= limit
                print(f"tactile-rl {' '.join(form):<32} {median:.2f} s")
                record.add(f"tactile-rl {' '.join(form)}", median, "s", ("<", limit))
    print(f"{len(FORMS) + len(REFUSALS) - slow} of {len(FORMS) + len(REFUSALS)} forms under "
          f"their targets ({LIMIT_S:.1f} s for --help and argument errors, "
          f"{REFUSAL_LIMIT_S:.1f} s for refused values)")
    record.write()
    return 1 if slow else 0


if __name__ == "__main__":
    sys.exit(main())
