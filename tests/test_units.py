"""The figures' finished units: kept as they finish, reused by --resume, refused for other
settings; the local pool records a failing unit and goes on, and its forked workers do not
keep their parent's run lock."""

from __future__ import annotations

from pathlib import Path

import pytest

from tactile_rl.trainers.executors import LocalExecutor
from tactile_rl.trainers.units import UnitStore, run_units


def square(x: int) -> list[int]:
    return [x, x * x]


def refuse(x: int) -> list[int]:
    raise AssertionError(f"unit {x} ran again")


def test_resume_reuses_the_finished_units_and_runs_the_rest(tmp_path: Path) -> None:
    store = UnitStore(tmp_path / "u", {"n": 3}, resume=False)
    assert run_units(square, [("a", 2), ("b", 3)], store=store) == {"a": [2, 4], "b": [3, 9]}
    again = UnitStore(tmp_path / "u", {"n": 3}, resume=True)
    assert again.has("a") and again.has("b") and not again.has("c")
    done: list[str] = []
    assert run_units(refuse, [("b", 3), ("a", 2)], store=again) == {"b": [3, 9], "a": [2, 4]}
    assert run_units(square, [("a", 2), ("c", 5)], store=again,
                     progress=lambda key, _, __, ___: done.append(key)) == {"a": [2, 4],
                                                                      "c": [5, 25]}
    assert done == ["c"]  # only the missing unit ran
    with pytest.raises(ValueError, match=r"other settings \(n differ\)"):
        UnitStore(tmp_path / "u", {"n": 4}, resume=True)
    UnitStore(tmp_path / "u", {"n": 4}, resume=False)  # without --resume: afresh
    assert not (tmp_path / "u" / "a.json").exists()


def test_the_pool_records_a_failing_unit_and_goes_on() -> None:
    """Two worker processes (Figure 5's test compares the pool's numbers with this
    process's): a unit that raises comes back as a Failure, the others as results."""
    outcomes = dict(LocalExecutor(2).imap(int, ["1", "x", "3"], errors=True))
    assert outcomes[0] == 1 and outcomes[2] == 3
    assert outcomes[1].error == "ValueError: invalid literal for int() with base 10: 'x'"
    assert "Traceback" in outcomes[1].traceback


def nap(seconds: float) -> float:
    import time

    time.sleep(seconds)
    return seconds


def test_a_forked_worker_does_not_keep_its_parents_run_lock(tmp_path: Path) -> None:
    """The pool's workers start while this process holds a run's lock; once it lets go, the
    run can be locked again while those workers still run (an inherited flock would keep it
    held until they end)."""
    from tactile_rl.trainers.run import run_lock

    with run_lock(tmp_path / "run"):
        results = LocalExecutor(2).imap(nap, [0.0, 3.0])
        assert next(results) == (0, 0.0)  # the workers are up (forked on Linux)
    with run_lock(tmp_path / "run"):  # the 3 s unit is still running
        pass
    assert list(results) == [(1, 3.0)]


def test_the_pool_spawns_instead_of_forking_in_a_process_that_started_ray(monkeypatch) -> None:
    """Ray's client threads hold locks that a forked child would inherit held."""
    import sys
    import types

    from tactile_rl.trainers.executors import start_method

    fake_ray = types.ModuleType("ray")
    fake_ray.is_initialized = lambda: False  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ray", fake_ray)
    linux = sys.platform.startswith("linux")
    assert start_method() == ("fork" if linux else "spawn")
    fake_ray.is_initialized = lambda: True  # type: ignore[attr-defined]
    assert start_method() == "spawn"


def slow_unit(job: tuple[str, int]) -> int:
    """A unit that marks its start, then runs for 30 s unless interrupted."""
    import time

    folder, n = job
    (Path(folder) / f"started-{n}").touch()
    end = time.monotonic() + 30
    while time.monotonic() < end:
        sum(range(1000))
    return n


def test_ctrl_c_stops_the_pool_and_keeps_the_finished_units(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]
                                                            ) -> None:
    """Ctrl-C while 2 of 4 units run on 2 workers: the KeyboardInterrupt comes within
    seconds, no third unit starts, the workers are gone, and the unit finished before is
    kept for --resume."""
    import os
    import signal
    import threading
    import time

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals are handled in the main thread only")
    store = UnitStore(tmp_path / "u", {}, resume=False)
    store.save("done", 0)
    jobs = [(f"u{n}", (str(tmp_path), n)) for n in range(4)]

    def interrupt_when_both_run() -> None:
        while len(list(tmp_path.glob("started-*"))) < 2:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_when_both_run, daemon=True).start()
    executor = LocalExecutor(2)
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        run_units(slow_unit, [("done", (str(tmp_path), 9)), *jobs], executor, store)
    assert time.monotonic() - start < 10  # the units were stopped (3 s grace), not run out
    time.sleep(0.5)
    assert sorted(p.name for p in tmp_path.glob("started-*")) == ["started-0", "started-1"]
    assert "interrupted: 1 of 5 units are finished and kept in" in capsys.readouterr().out
    assert store.has("done") and not store.has("u0")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
