"""The finger figure scripts run on their --quick budget and write their PNG and JSON."""

from __future__ import annotations

import json

import pytest

from tactile_rl.trainers.experiments import fig6, fig7, fig11, run_as_script

# One xdist worker runs the module: the figures' recordings are made once, in its cache.
pytestmark = pytest.mark.xdist_group("finger-figures")


@pytest.mark.parametrize("module", [  # make test-fast draws fig11 only
    pytest.param(fig6, marks=pytest.mark.slow), pytest.param(fig7, marks=pytest.mark.slow),
    fig11], ids=["fig6", "fig7", "fig11"])
def test_quick_figure_writes_png_and_json(module, tmp_path, recordings_cache):
    cache, out = recordings_cache, tmp_path  # the recordings shared: recorded once
    assert run_as_script(module.add_arguments, module.run, None,
                         ["--quick", "--out", str(out), "--cache", str(cache)]) == 0
    name = module.__name__.rsplit(".", 1)[-1]
    assert (out / f"{name}.png").stat().st_size > 1000
    payload = json.loads((out / f"{name}.json").read_text())
    assert payload["repetitions"] == 4 and len(payload["channels"]) == 3


def test_negative_repetitions_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:  # refused by the parser, before the figure runs
        run_as_script(fig7.add_arguments, fig7.run, None,
                      ["--repetitions", "0", "--out", str(tmp_path), "--no-cache"])
    assert stop.value.code == 2
    assert "--repetitions: must be an integer >= 1, got 0" in capsys.readouterr().err


@pytest.mark.parametrize("protocol, free_tap", [("all", 20), ("balanced", 5)])
def test_fig11_protocols_count_the_windows_and_the_confusion(protocol, free_tap, tmp_path,
                                                             recordings_cache):
    # 4 repetitions of each movement on 5 surfaces: all windows give 20 free and 20 tap
    # (4 per surface) and 4 slides per surface; balanced keeps 4 // 5 -> 1 free and 1 tap
    # per surface.
    cache, out = recordings_cache, tmp_path
    assert run_as_script(fig11.add_arguments, fig11.run, None,
                         ["--quick", "--out", str(out), "--cache", str(cache),
                          "--protocol", protocol, "--k", "7", "15"]) == 0
    name = "fig11" if protocol == "all" else "fig11-balanced"
    payload = json.loads((out / f"{name}.json").read_text())
    assert payload["samples_per_class"] == [free_tap, free_tap, 4, 4, 4, 4, 4]
    confusion = payload["confusion"]  # summed over the 10 clustering seeds
    assert [sum(row) for row in confusion] == [10 * n for n in payload["samples_per_class"]]
    n = sum(payload["samples_per_class"])
    assert sum(payload["accuracy_over_10_seeds"]) == pytest.approx(
        sum(confusion[i][i] for i in range(7)) / n)
    assert sorted(payload["accuracy_by_k"]) == ["10", "15", "7"]
    for cell in payload["most_confused"]:
        i, j = payload["classes"].index(cell["true"]), payload["classes"].index(cell["predicted"])
        assert i != j and confusion[i][j] == cell["count"]
