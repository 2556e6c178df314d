"""Curious exploration as a run of the one loop (:mod:`tactile_rl.trainers.run_loop`).

:func:`exploration_spec` says what an exploration run is (its configuration, factory and
metrics); :func:`explore` runs it in a folder or in memory. The command ``tactile-rl explore``
(:mod:`tactile_rl.trainers.explore`) parses options into a
:class:`tactile_rl.trainers.run_config.RunConfig` and calls :func:`explore`.

Metrics, one row per episode: each inSkill's intrinsic reward, the progressor's calls, the
explorer's share, the greedy call at the start, the states visited in the episode and, for
every env, ``states_covered`` (the distinct states visited so far). The chain walk adds the
furthest state reached; the finger each cluster's steps and each inSkill's nearest movement
class (free, tap, slide); the real finger its hardware counters (its callback).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import CuriousAgent, EpisodeResult, World
from tactile_rl.envs.finger_observer import nearest_movements
from tactile_rl.trainers.options.run_folder import DEFAULT_KEEP
from tactile_rl.trainers.run import EXPLORATION
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.run_factory import build
from tactile_rl.trainers.run_loop import Callback, Run, RunSpec, run

COMMON_FIELDS = ("progressor_calls", "explorer_calls", "explorer_steps", "progressor_greedy",
                 "states_visited")
CHAIN_FIELDS = ("furthest_state", "furthest_so_far")
"""The chain walk's own columns: how far along the chain the walk got."""
FINGER_FIELDS = ("cluster_counts", "inskill_names")


def metric_fields(config: RunConfig, n_modules: int) -> list[str]:
    """The metrics columns of an exploration run (the loop adds ``states_covered`` and its
    callbacks' columns)."""
    k = config.agent.k
    chain = list(CHAIN_FIELDS) if config.family == "chain-walk" else []
    finger = list(FINGER_FIELDS) if config.entry.finger else []
    seed = ["seed"] if config.agents > 1 else []
    return (["episode", *seed, *(f"intrinsic_reward_{j}" for j in range(k)), *COMMON_FIELDS,
             *chain,
             "boundaries", *finger, *(f"lspi_iterations_{m}" for m in range(n_modules))])


def module_name(agent: CuriousAgent, module: int) -> str:
    """A module's short name: I1..Ik, X (explorer), G (progressor), E0.. (exSkills)."""
    layout = agent.layout
    if module < layout.k:
        return f"I{module + 1}"
    if module == layout.explorer:
        return "X"
    if module == layout.progressor:
        return "G"
    return f"E{module - layout.k - 1}"


def metrics_row(run: Run, result: EpisodeResult, b: int = 0) -> dict[str, Any]:
    """Agent ``b``'s metrics of one exploration episode."""
    agent = run.agent
    record, layout = result.record.agent(b), agent.layout
    from_progressor = [(called, steps) for caller, called, steps, _ in record.calls
                       if caller == layout.progressor]
    calls = [module_name(agent, called) for called, _ in from_progressor]
    seed = int(run.spec.config["seed"]) + b
    row: dict[str, Any] = {"seed": seed} if "seed" in run.spec.fields else {}
    row.update({f"intrinsic_reward_{j}": repr(value)
                for j, value in enumerate(result.progress[b].tolist())})
    greedy = int(agent.policy[b, layout.progressor, record.start_state])
    row.update(progressor_calls=";".join(calls), explorer_calls=calls.count("X"),
               explorer_steps=sum(steps for called, steps in from_progressor
                                  if called == layout.explorer),
               progressor_greedy=module_name(agent, layout.module_of_action(greedy)),
               states_visited=len(set(record.visited)))
    if "furthest_state" in run.spec.fields:
        # this agent's row of the episode before (the rows come agent by agent, episode by
        # episode): its running maximum, without rescanning the run's rows
        previous = run.rows[-agent.size + b] if len(run.rows) >= agent.size else None
        before = -1 if previous is None else int(previous["furthest_so_far"])
        furthest = max(record.visited) if record.visited else -1
        row.update(furthest_state=furthest, furthest_so_far=max(before, furthest))
    abstractor = agent.abstractor
    if isinstance(abstractor, EqualDivision):
        boundaries = abstractor.boundaries()
        edges = boundaries[b] if boundaries.dim() > 1 else boundaries
        row["boundaries"] = ";".join(repr(edge) for edge in edges.tolist())
    else:
        row["boundaries"] = ""
    if "cluster_counts" in run.spec.fields:
        row["cluster_counts"] = ";".join(str(record.clusters.count(j))
                                         for j in range(agent.config.k))
        row["inskill_names"] = ";".join(inskill_classes(agent, run.world) or [])
    for m, iterations in enumerate(result.lspi.iterations[b].tolist()):
        row[f"lspi_iterations_{m}"] = iterations
    return row


def inskill_classes(agent: CuriousAgent, world: World) -> list[str] | None:
    """On the finger, each inSkill's nearest scripted movement class (free, tap, slide) by
    its cluster centre; None elsewhere."""
    observer = getattr(world, "observer", None)
    if observer is None or agent.abstractor is None:
        return None
    return nearest_movements(agent.abstractor.centres(), observer.movement_references)[0]


def setup_line(config: RunConfig) -> str | None:
    """What the start-up of a run does before its first episode, if it takes a while."""
    if not config.entry.finger:
        return None
    connect = "connecting to the finger, then " if config.env == "finger-hw" else ""
    return (f"setting up: {connect}recording the calibration on {config.finger.surface} "
            f"({config.finger.calibration_repetitions} scripted repetitions of free, tap and "
            f"slide) to choose the channels and the references ...")


def exploration_spec(config: RunConfig) -> RunSpec:
    """The exploration run ``config`` describes, for :func:`tactile_rl.trainers.run_loop.run`."""
    from tactile_rl.agent.layout import ModuleLayout

    n_modules = ModuleLayout(1, config.agent.k, 0, config.agent.ex_skill_actions).n_modules
    return RunSpec(kind=EXPLORATION, command="explore", config=config.to_dict(),
                   free=("episodes", "hardware"), episodes=config.episodes,
                   checkpoint_every=config.checkpoint_every,
                   build=lambda run_dir: build(config, run_dir), row=metrics_row,
                   fields=metric_fields(config, n_modules), name=config.default_name(),
                   setup_line=setup_line(config), agents=config.agents)


def default_callbacks(config: RunConfig) -> list[Callback]:
    """What the env itself adds to every run on it (the real finger's monitor)."""
    if config.env == "finger-hw":
        from tactile_rl.trainers.hardware_run import HardwareCallback

        return [HardwareCallback()]
    return []


def explore(config: RunConfig, run_dir: Path | None, *, resume: bool = False,
            quiet: bool = True, keep: int = DEFAULT_KEEP,
            callbacks: Sequence[Callback] = ()) -> CuriousAgent:
    """Run (or continue) curious exploration; returns the trained agent.

    Args:
        config: the run (on resume: the saved one, ``episodes`` and ``hardware`` aside).
        run_dir: the run folder (a new run needs one that holds no run); None: in memory.
        resume: continue from ``last.pt``.
        quiet: no progress bar and no set-up line.
        keep: periodic checkpoints kept besides ``last.pt``.
        callbacks: what the caller adds (the env's own, such as the real finger's monitor,
            are added here).

    Raises:
        HardwareStopError: on the real finger, an unrecoverable fault or Ctrl-C stopped the
            run cleanly (motors disabled, ``last.pt`` at the last completed episode).
        RunInterrupted: Ctrl-C elsewhere (``last.pt`` at the last checkpoint).
        RunFolderError: the folder cannot be used as asked (in use, holds another run, ...).
    """
    done = run(exploration_spec(config), run_dir, resume=resume, quiet=quiet, keep=keep,
               callbacks=[*default_callbacks(config), *callbacks])
    return done.agent
