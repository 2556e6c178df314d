"""The finger figure scripts run on their --quick budget and write their PNG and JSON."""

from __future__ import annotations

import json

import pytest

from trainers.experiments import fig6, fig7, fig11, run_as_script


@pytest.mark.parametrize("module", [fig6, fig7, fig11], ids=["fig6", "fig7", "fig11"])
def test_quick_figure_writes_png_and_json(module, tmp_path_factory):
    cache = tmp_path_factory.getbasetemp() / "finger-cache"  # shared: recorded once
    out = tmp_path_factory.mktemp("out")
    assert run_as_script(module.add_arguments, module.run, None,
                         ["--quick", "--out", str(out), "--cache", str(cache)]) == 0
    name = module.__name__.rsplit(".", 1)[-1]
    assert (out / f"{name}.png").stat().st_size > 1000
    payload = json.loads((out / f"{name}.json").read_text())
    assert payload["repetitions"] == 4 and len(payload["channels"]) == 3


def test_negative_repetitions_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="--repetitions"):
        run_as_script(fig7.add_arguments, fig7.run, None,
                      ["--repetitions", "0", "--out", str(tmp_path), "--no-cache"])
