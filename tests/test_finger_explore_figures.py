"""Figures 9 and 10 from a quick finger exploration run: PNG + JSON, and the run reused."""

from __future__ import annotations

import argparse
import json

import pytest

from tactile_rl.envs.finger.scripted import MOVEMENTS
from tactile_rl.envs.finger.simulation import PRIMITIVE_NAMES
from tactile_rl.trainers.experiments import fig9, fig10


def parse(module, *argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.mark.slow
def test_fig9_and_fig10_quick_write_png_and_json_from_one_run(tmp_path):
    run_dir, out = tmp_path / "run", tmp_path / "figures"
    common = ("--quick", "--surface", "coarse-textile", "--run-dir", str(run_dir),
              "--out", str(out))
    assert fig9.run(parse(fig9, *common)) == 0
    made = (run_dir / "last.pt").stat().st_mtime_ns
    assert fig10.run(parse(fig10, *common)) == 0
    assert (run_dir / "last.pt").stat().st_mtime_ns == made  # reused, not rerun
    for name in ("fig9", "fig10"):
        assert (out / f"{name}.png").stat().st_size > 10_000
    nine = json.loads((out / "fig9.json").read_text())
    ten = json.loads((out / "fig10.json").read_text())
    assert len(nine["intrinsic_reward"]) == 5 and nine["episode"] == list(range(1, 7))
    assert nine["r_x"] == 0.2 and nine["surface"] == "coarse_textile"
    assert nine["names"] == ten["names"] and set(ten["names"]) <= set(MOVEMENTS)
    assert sorted(j for js in ten["coverage"].values() for j in js) == [1, 2, 3, 4, 5]
    skill = ten["inskills"][0]
    assert len(skill["max_q"]) == 6 and len(skill["greedy_action"][0]) == 6
    assert len(skill["mean_spectrum_db"]) == 3 and len(skill["mean_spectrum_db"][0]) == 63
    assert set(skill["distances"]) == set(MOVEMENTS)
    assert skill["name"] == min(skill["distances"], key=skill["distances"].get)


def test_fig10_has_a_key_for_every_action_code():
    key = fig10.action_key()
    for code, name in zip(fig10.PRIMITIVE_LABELS, PRIMITIVE_NAMES, strict=True):
        assert f"{code} {name}" in key
    assert "fr flex+release" in key and "-r release" in key  # (+1, -1) and (0, -1)
    assert "X calls the explorer" in key
