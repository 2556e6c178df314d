"""``tactile-rl reproduce pretrained``: the released skill sets in ``checkpoints/pretrained/``.

Each file is what one curious exploration run learned, made exactly as its ``tactile-rl
explore`` command (``RELEASES``: fixed seed 0, the CLI's defaults):

- ``finger-<surface>.pt``: the simulated finger on each of the 5 surfaces, 100 episodes,
  k = 5 (Table 1's finger column, k-means on 3-channel spectra);
- ``chain-walk-k{4,7,10}.pt``: the chain walk, 200 episodes, k = 4, 7, 10.

A skill set holds the run's ``config``, the agent's ``state_dict`` (model, Q-values and greedy
policies of every module, the abstractor with its buffer of the last observations, the
decision generator), ``episode``, ``abstractor`` and a small ``skill_set`` summary. It drops
what only a resumed exploration needs: the world's state (physics, sensor stream, filters).
The records are deflated (``save_checkpoint(compress=True)``); ``load_checkpoint`` reads a
skill set like any checkpoint, and ``tactile-rl exploit --skills FILE`` loads it.

On the machine that made them every file regenerates bit-exactly; on another CPU a finger
set may differ in float rounding (docs/pretrained.md#across-machines). ``--check``
regenerates into a temporary folder and judges each file against the tracked one
(:mod:`tactile_rl.trainers.experiments.skill_set_levels`): bit-exact (``torch.save``'s bytes,
the uncompressed records, match), behaviourally equal (the same skills, with the figures that
show it) or different; it exits 1 if any is different. ``--only NAME`` makes one file.

The releases are made by ``--workers`` local processes (default 2) or, with ``--ray
[ADDRESS]``, on Ray (:mod:`tactile_rl.trainers.executors`). ``--resume`` skips the files this
command
already wrote into ``--out`` that are still unchanged (recorded with their SHA-256 in
``<out>/.units``, :mod:`tactile_rl.trainers.units`).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from tactile_rl.trainers.checkpoint import file_sha256, load_checkpoint, save_checkpoint
from tactile_rl.trainers.executors import executor_from_args
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.releases import SEED, Release, releases
from tactile_rl.trainers.experiments.skill_set_levels import BIT_EXACT, DIFFERENT, EQUAL, judge
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.options.explore import add_arguments as add_explore_arguments
from tactile_rl.trainers.options.figures import pretrained_arguments as add_arguments
from tactile_rl.trainers.run import read_metrics
from tactile_rl.trainers.run_config import RunConfig, config_from_args
from tactile_rl.trainers.run_summary import coverage_episode
from tactile_rl.trainers.stabilisation import stabilisation
from tactile_rl.trainers.units import UnitStore, run_units

SKILL_SET_KEYS = ("format_version", "config", "agent", "episode", "abstractor", "skill_set")
"""The keys of a released skill set (``load_checkpoint`` adds nothing)."""


def release_config(release: Release) -> RunConfig:
    """The release's run configuration, parsed from its options as the CLI parses them."""
    parser = argparse.ArgumentParser()
    add_explore_arguments(parser)
    return config_from_args(parser.parse_args(list(release.options)))


def summary(config: RunConfig, rows: list[dict[str, str]]) -> dict[str, Any]:
    """What the run found, from its metrics (plain values, kept in the file)."""
    agent = config.agent
    if config.env == "finger-sim":
        return {"inskill_names": rows[-1]["inskill_names"].split(";"),
                "explorer_takeover_from": stabilisation(
                    rows, agent.k, agent.r_x, agent.tau_e)["explorer_takeover_from"]}
    return {"whole_chain_reached_in": coverage_episode(rows, config.chain_walk.n_states)}


def skill_set(release: Release) -> dict[str, Any]:
    """Run the release's exploration (in a temporary folder) and return its skill set."""
    config = release_config(release)
    with tempfile.TemporaryDirectory(prefix=f"{release.name}-") as tmp:
        run_dir = Path(tmp) / "run"
        torch.manual_seed(config.seed)  # as ``tactile-rl explore`` does (nothing draws from it)
        agent = explore(config, run_dir)
        rows = read_metrics(run_dir / "metrics.csv")
    return {"config": config.to_dict(), "agent": agent.state_dict(),
            "episode": int(agent.episode), "abstractor": config.abstractor_kind,
            "skill_set": {"name": release.name, "command": release.command,
                          "seed": config.seed, "episodes": config.episodes,
                          **summary(config, rows)}}


def write(release: Release, out_dir: Path) -> Path:
    """Make one skill set file in ``out_dir``."""
    return save_checkpoint(out_dir / f"{release.name}.pt", skill_set(release), compress=True)


def made(job: tuple[str, str]) -> dict[str, Any]:
    """One unit: write the release ``job[0]`` into the folder ``job[1]``; its file, SHA-256
    and seconds."""
    name, out_dir = job
    start = time.perf_counter()
    path = write(releases()[name], Path(out_dir))
    return {"path": str(path), "sha256": file_sha256(path), "seconds": time.perf_counter() - start}


def differences(made: Path, tracked: Path) -> list[str]:
    """The entries in which two checkpoints differ (for a mismatch message)."""
    if not tracked.is_file():
        return ["the tracked file is missing"]
    a, b = load_checkpoint(made), load_checkpoint(tracked)
    out: list[str] = []

    def walk(x: Any, y: Any, where: str) -> None:
        if isinstance(x, dict) and isinstance(y, dict):
            for key in sorted(set(x) | set(y), key=str):
                if key not in x or key not in y:
                    out.append(f"{where}/{key}: only in one file")
                else:
                    walk(x[key], y[key], f"{where}/{key}")
        elif isinstance(x, torch.Tensor) and isinstance(y, torch.Tensor):
            if x.dtype != y.dtype or x.shape != y.shape or not torch.equal(x, y):
                out.append(f"{where}: tensors differ")
        elif x != y:
            out.append(f"{where}: {x!r} != {y!r}"[:200])

    walk(a, b, "")
    return out or ["same values, different bytes (torch.save's layout changed?)"]


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)  # small solves: threads only contend (docs/design.md#threads)
    if args.check and args.resume:
        raise ValueError("--resume is for making the files; --check regenerates them all")
    executor = executor_from_args(args)
    chosen = [releases()[name] for name in (args.only or releases())]
    with tempfile.TemporaryDirectory(prefix="pretrained-check-") as tmp:
        out_dir = Path(tmp) if args.check else args.out
        store = UnitStore(out_dir / ".units", {"seed": SEED}, args.resume)
        for release in chosen:  # a file changed since it was made is made again
            kept = store.load(release.name)
            if kept is not None and not (Path(kept["path"]).is_file()
                                         and file_sha256(Path(kept["path"])) == kept["sha256"]):
                store.path(release.name).unlink()
        mismatches = 0
        levels = dict.fromkeys((BIT_EXACT, EQUAL, DIFFERENT), 0)

        def report(name: str, result: dict[str, Any], kept: bool = False) -> None:
            nonlocal mismatches
            path = Path(result["path"])
            digest = file_sha256(path)
            line = (f"{name}: {path.stat().st_size / 1024:.0f} KiB, "
                    f"sha256 {digest[:12]}, {result['seconds']:.1f} s")
            if args.check:
                tracked = args.out / path.name
                verdict = judge(path, tracked)
                levels[verdict.level] += 1
                line += f": {verdict.line()}"
                if verdict.level == BIT_EXACT:
                    exact = digest == file_sha256(tracked)
                    line += ", matches " + str(tracked) + (
                        "" if exact else " (same records, compressed differently)")
                elif verdict.level == DIFFERENT:
                    mismatches += 1
                    line += f"; DIFFERS from {tracked}: " + "; ".join(
                        differences(path, tracked)[:5])
            else:
                line += f": {'kept (made by an earlier run)' if kept else 'wrote'} {path}"
            print(line, flush=True)

        kept = {r.name for r in chosen if store.has(r.name)}
        results = run_units(made, [(release.name, (release.name, str(out_dir.resolve())))
                                   for release in chosen], executor, store,
                            lambda name, result, _, __: report(name, result))
        for name in sorted(kept, key=[r.name for r in chosen].index):
            report(name, results[name], kept=True)
    if args.check:
        print(f"{len(chosen)} skill sets: {levels[BIT_EXACT]} bit-exact, {levels[EQUAL]} "
              f"behaviourally equal, {levels[DIFFERENT]} different")
    return 1 if mismatches else 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
