"""``tactile-rl explore``: curious exploration runs with checkpoints and exact resume.

The envs (``--env``, :mod:`tactile_rl.trainers.env_registry`): the chain walk (section 3.1),
the simulated finger (``--env finger-sim --surface coarse-textile``, section 3.2.2), the real
finger or its emulator (``--env finger-hw --serial PATH --udp HOST:PORT``) and any gymnasium
env (``--env gym:<ID>``, continuous observations through an abstractor:
``--abstractor kmeans --abstract-states 16``).

A run folder (default ``./runs/<env>-k<k>-seed<seed>``; its layout, lock, checkpoint
retention and resume checks: :mod:`tactile_rl.trainers.run`) holds ``config.json``,
``metrics.csv`` (one row per episode), the newest periodic checkpoints and ``last.pt``.
``--resume`` continues from ``last.pt`` bit-exactly: the agent, its generators, the
abstractor, the model and the world's state are all in the checkpoint. On the real finger the
physical world cannot be restored: resume is exact for the learner and repositions the finger
at the next episode's start; ``last.pt`` is written after every episode there. The loop
itself is :mod:`tactile_rl.trainers.run_loop`; this module parses, runs and summarises.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import torch

from tactile_rl.trainers.cli_parser import CommandParser
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.hardware_run import (
    EXIT_FAULT,
    SETUP_FAULTS,
    HardwareStopError,
    counter_columns,
    setup_fault_message,
)
from tactile_rl.trainers.locations import RUNS_ROOT
from tactile_rl.trainers.options.explore import add_arguments
from tactile_rl.trainers.run import (
    EXIT_INTERRUPTED,
    RunInterrupted,
    read_metrics,
    resume_command,
    saved_episodes,
)
from tactile_rl.trainers.run_config import RunConfig, config_from_args
from tactile_rl.trainers.run_loop import Callback, LoggerCallback
from tactile_rl.trainers.run_summary import coverage_line
from tactile_rl.trainers.stabilisation import stabilisation


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    run_dir = args.run_dir or RUNS_ROOT / config.default_name()
    if args.resume and args.episodes is None:  # continue to the run's own budget
        episodes = saved_episodes(run_dir)
        if episodes is not None:
            config = dataclasses.replace(config, episodes=episodes)
    torch.manual_seed(config.seed)  # nothing should draw from it; seeded in case a library does
    if config.entry.finger:
        # small solves and windows: threads only contend (docs/design.md#threads)
        torch.set_num_threads(1)
    callbacks: list[Callback] = [] if args.logger is None else [LoggerCallback(args.logger)]
    callbacks += end_of_run_callbacks(config, run_dir)
    try:
        agent = explore(config, run_dir, resume=args.resume, quiet=args.quiet,
                        keep=args.keep_checkpoints, callbacks=callbacks)
    except (HardwareStopError, RunInterrupted) as stop:
        parser = CommandParser()
        add_arguments(parser)
        print(f"tactile-rl explore: "
              f"{stop.describe(resume_command('explore', parser, args, run_dir))}",
              file=sys.stderr)
        if isinstance(stop, HardwareStopError) and not stop.interrupted:
            return EXIT_FAULT
        return EXIT_INTERRUPTED
    except SETUP_FAULTS as error:  # connecting or calibrating
        print(f"tactile-rl explore: hardware fault before the first episode: "
              f"{setup_fault_message(error)}", file=sys.stderr)
        return EXIT_FAULT
    rows = read_metrics(run_dir / "metrics.csv")
    last = f"last checkpoint {run_dir / 'last.pt'} (episode {int(agent.episode)})"
    if config.agents > 1:
        for seed in config.seeds:
            own = [row for row in rows if int(row["seed"]) == seed]
            print(f"seed {seed}: {coverage_line(config.to_dict(), own, agent.n_states)}")
        print(f"{config.agents} agents x {int(agent.episode)} episodes in {run_dir}; {last}")
        return 0
    covered = coverage_line(config.to_dict(), rows, agent.n_states)
    if config.entry.finger:
        agent_config = config.agent
        stable = stabilisation(rows, agent_config.k, agent_config.r_x,
                               agent_config.tau_e)["explorer_takeover_from"]
        print(f"{len(rows)} episodes in {run_dir} ({config.finger.surface}, "
              f"{config.abstractor_kind}); {covered}; "
              + (f"the explorer took over (the inSkills stabilised) from episode {stable}"
                 if stable is not None else
                 "the inSkills did not stabilise (the explorer did not take over)")
              + f"; {last}")
        if config.env == "finger-hw":
            totals = {name: sum(int(r[name]) for r in rows) for name in counter_columns()}
            print("hardware counters over the run's episodes: "
                  + " ".join(f"{k}={v}" for k, v in totals.items() if v)
                  + f" (per episode: metrics.csv; log: {run_dir / 'hardware.log'})")
        return 0
    for callback in callbacks:
        line = getattr(callback, "summary", None)
        if line:
            covered += f"; {line}"
    print(f"{len(rows)} episodes in {run_dir}; {covered}; {last}")
    return 0


def end_of_run_callbacks(config: RunConfig, run_dir: Path) -> list[Callback]:
    """What a run on a gym env reports at its end (on a continuous one: the inSkills' success
    at reaching their clusters, and the abstraction picture)."""
    if config.family != "gym":
        return []
    from tactile_rl.trainers.abstraction_report import AbstractionReport

    return [AbstractionReport()]
