"""``tactile-rl explore``: curious exploration runs with checkpoints and exact resume.

Three worlds: the chain walk (``--env chain-walk``, section 3.1), the simulated finger
(``--env finger-sim --surface coarse-textile``, section 3.2.2: Table 1's finger parameters,
k-means on 3-channel spectra, or ``--abstractor autoencoder``) and the real finger or its
emulator (``--env finger-hw --serial PATH --udp HOST:PORT``: the same agent, abstractor and
observation processing over the hardware env; :mod:`tactile_rl.trainers.hardware_run` adds the
hardware
counters, the run log and the clean stop on a fault).

A run folder (default ``./runs/<env>-k<k>-seed<seed>``; its layout, lock, checkpoint
retention and resume checks: :mod:`tactile_rl.trainers.run`) holds ``config.json``, ``metrics.csv``
(one
row per episode), the newest ``checkpoint-<episode>.pt`` (every ``--checkpoint-every``
episodes, ``--keep-checkpoints`` of them) and ``last.pt``. ``--resume`` continues from
``last.pt`` bit-exactly: the agent, its generator, the abstractor, the model and the world's
generator are all in the checkpoint (on the finger also the physics, the sensor stream and the
filter state), and metrics rows written after it are dropped before continuing. On the real finger
the physical world cannot be restored: resume is exact for the learner (agent, abstractor,
model, generators) and repositions the finger at the next episode's start; ``last.pt`` is
written after every episode there.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from tactile_rl.abstractors import Abstractor, EqualDivision, make_abstractor
from tactile_rl.agent import AgentConfig, CuriousAgent, EpisodeResult, World
from tactile_rl.config import ModelConfig
from tactile_rl.envs.chain_walk import ChainWalk, ChainWalkConfig
from tactile_rl.envs.finger_observer import nearest_movements
from tactile_rl.envs.finger_world import FingerWorld, FingerWorldConfig
from tactile_rl.envs.hardware_world import HardwareFingerWorld, HardwareLink
from tactile_rl.trainers.checkpoint import load_checkpoint
from tactile_rl.trainers.cli_parser import CommandParser
from tactile_rl.trainers.config_cli import overrides_from_args
from tactile_rl.trainers.hardware_run import (
    EXIT_FAULT,
    SETUP_FAULTS,
    HardwareMonitor,
    HardwareStopError,
    counter_columns,
    encoder_calibration_for,
    run_log,
    setup_fault_message,
)
from tactile_rl.trainers.locations import RUNS_ROOT
from tactile_rl.trainers.options.explore import (
    ENV_ABSTRACTORS,
    ENVS,
    FINGER_ENVS,
    GYM_PREFIX,
    QUICK_CALIBRATION_REPETITIONS,
    QUICK_EPISODES,
    add_arguments,
)
from tactile_rl.trainers.options.run_folder import DEFAULT_KEEP
from tactile_rl.trainers.run import (
    ABSTRACTOR_SEED_OFFSET,
    AGENT_SEED_OFFSET,
    EXIT_INTERRUPTED,
    EXPLORATION,
    MetricsLog,
    RunFolder,
    RunInterrupted,
    check_budget,
    check_keep,
    check_same_config,
    metrics_up_to,
    open_run,
    read_metrics,
    require_kind,
    resume_command,
    save_run_checkpoint,
    saved_episodes,
    write_config,
)
from tactile_rl.trainers.run_summary import coverage_episode
from tactile_rl.trainers.stabilisation import stabilisation


@dataclass(frozen=True)
class RunConfig:
    """What a run is: the env, the agent and the budget."""

    env: str = "chain-walk"
    episodes: int = 200
    seed: int = 0
    checkpoint_every: int = 50
    agent: AgentConfig = dataclasses.field(default_factory=AgentConfig)
    chain_walk: ChainWalkConfig = dataclasses.field(default_factory=ChainWalkConfig)
    finger: FingerWorldConfig = dataclasses.field(default_factory=FingerWorldConfig)
    """The finger's world (on ``finger-hw``: its surface, channels and spectrum)."""
    hardware: HardwareLink = dataclasses.field(default_factory=HardwareLink)
    """Where the real finger is (``finger-hw``); a resume may change it."""
    abstractor: str = ""
    """The abstractor (``ENV_ABSTRACTORS``); empty: the env's default."""

    def __post_init__(self) -> None:
        if self.env not in ENVS and not (self.env.startswith(GYM_PREFIX)
                                         and len(self.env) > len(GYM_PREFIX)):
            raise ValueError(f"env must be one of {', '.join(ENVS)} or gym:<ID> (a gymnasium "
                             f"env with discrete observations and actions); got {self.env!r}")
        for name in ("episodes", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if self.env == "finger-hw" and not self.hardware.serial:
            raise ValueError("--env finger-hw needs --serial PATH: the motion controllers' "
                             "port (e.g. /dev/ttyUSB0), or the emulator's (`tactile-rl "
                             "emulate --serial-link PATH`)")
        choices = ENV_ABSTRACTORS[self.family]
        if self.abstractor and self.abstractor not in choices:
            raise ValueError(f"abstractor must be one of {', '.join(choices)} "
                             f"for env {self.env}; got {self.abstractor!r}")

    @property
    def family(self) -> str:
        """The env's kind: chain-walk, finger-sim, finger-hw or gym."""
        return "gym" if self.env.startswith(GYM_PREFIX) else self.env

    @property
    def abstractor_kind(self) -> str:
        """The abstractor actually used (the env's default when ``abstractor`` is empty)."""
        return self.abstractor or ENV_ABSTRACTORS[self.family][0]

    def default_name(self) -> str:
        if self.env in FINGER_ENVS:
            surface = self.finger.surface.replace("_", "-")
            suffix = "" if self.abstractor_kind == "kmeans" else f"-{self.abstractor_kind}"
            return f"{self.env}-{surface}-k{self.agent.k}{suffix}-seed{self.seed}"
        return f"{self.env.replace(':', '-')}-k{self.agent.k}-seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RunConfig:
        agent = dict(values["agent"])
        agent["model"] = ModelConfig(**agent["model"])
        chain = dict(values["chain_walk"])
        chain["goal_states"] = tuple(chain["goal_states"])
        finger = dict(values.get("finger", {}))  # runs made before the finger env have none
        if "channels" in finger:
            finger["channels"] = tuple(finger["channels"])
        hardware = HardwareLink(**values.get("hardware", {}))  # none before the real finger
        return cls(**{**values, "agent": AgentConfig(**agent),
                      "chain_walk": ChainWalkConfig(**chain),
                      "finger": FingerWorldConfig(**finger), "hardware": hardware})


def gym_world(env_id: str, seed: int) -> World:
    """A gymnasium env through TorchRL's ``GymEnv``, as the engine's world."""
    try:
        from torchrl.envs import GymEnv
    except ImportError as error:  # pragma: no cover - torchrl is a dependency
        raise ValueError(f"--env gym:{env_id} needs TorchRL's GymEnv: {error}") from error
    try:
        import gymnasium  # noqa: F401
    except ImportError as error:
        raise ValueError(f"--env gym:{env_id} needs gymnasium: pip install "
                         f"'tactile-rl[gym]'") from error
    from tactile_rl.agent.torchrl_world import TorchRLWorld

    try:
        env = GymEnv(env_id)
    except Exception as error:  # gymnasium's own errors name the problem
        raise ValueError(f"--env gym:{env_id}: gymnasium could not make it: {error}") from error
    env.set_seed(seed)
    return TorchRLWorld(env)


def build(config: RunConfig, run_dir: Path | None = None) -> tuple[CuriousAgent, World]:
    """The agent and its world for a run (seeded from ``config.seed``).

    On the finger the world records its calibration recording (channel selection, reference
    spectra) first; the abstractor clusters the world's flattened spectra. On the real finger
    the world connects to it (its encoder calibration:
    :func:`tactile_rl.trainers.hardware_run.encoder_calibration_for`, which may keep it in
    ``run_dir``); close it with ``world.close()``.
    """
    world: World
    abstractor: Abstractor
    if config.family == "gym":
        world = gym_world(config.env[len(GYM_PREFIX):], config.seed)
        abstractor = EqualDivision(config.agent.k)  # over the state index, as on the chain
        sensor_key, learn_key = "state", "state"
    elif config.env == "chain-walk":
        world = ChainWalk(config.chain_walk, seeds=[config.seed])
        abstractor = EqualDivision(config.agent.k)
        sensor_key, learn_key = "sensor", "state"  # it learns the true states' range
    else:
        if config.env == "finger-hw":
            encoder_calibration = encoder_calibration_for(config.hardware, run_dir)
            world = HardwareFingerWorld.connect(config.hardware, encoder_calibration, config.finger,
                                                seed=config.seed)
        else:
            world = FingerWorld(config.finger, seed=config.seed)
        abstractor = make_abstractor(config.abstractor_kind, config.agent.k,
                                     num_features=world.num_features,
                                     seed=config.seed + ABSTRACTOR_SEED_OFFSET)
        sensor_key, learn_key = "spectrum", "spectrum"
    agent = CuriousAgent(world.n_states, world.n_primitives, config.agent, abstractor,
                         seeds=config.seed + AGENT_SEED_OFFSET, sensor_key=sensor_key,
                         learn_key=learn_key)
    return agent, world


METRIC_FIELDS_FIXED = ("episode", "progressor_calls", "explorer_calls", "explorer_steps",
                       "progressor_greedy", "states_visited", "furthest_state",
                       "furthest_so_far", "boundaries")


def metric_fields(agent: CuriousAgent, env: str = "chain-walk") -> list[str]:
    """The metrics CSV's columns (the finger adds each cluster's step count per episode and
    each inSkill's nearest movement class after it; the real finger then its hardware
    counters over the episode)."""
    k, n_modules = agent.config.k, agent.layout.n_modules
    extra = ["cluster_counts", "inskill_names"] if env in FINGER_ENVS else []
    hardware = counter_columns() if env == "finger-hw" else []
    return (["episode"] + [f"intrinsic_reward_{j}" for j in range(k)]
            + list(METRIC_FIELDS_FIXED[1:]) + extra
            + [f"lspi_iterations_{m}" for m in range(n_modules)] + hardware)


def module_name(agent: CuriousAgent, module: int) -> str:
    layout = agent.layout
    if module < layout.k:
        return f"I{module + 1}"
    if module == layout.explorer:
        return "X"
    if module == layout.progressor:
        return "G"
    return f"E{module - layout.k - 1}"


def metrics_row(agent: CuriousAgent, result: EpisodeResult, furthest_so_far: int,
                env: str = "chain-walk", names: list[str] | None = None) -> dict:
    """One episode's metrics; ``names``: each inSkill's nearest movement class (finger)."""
    record = result.record.agent(0)
    layout = agent.layout
    from_progressor = [(called, steps) for caller, called, steps, _ in record.calls
                       if caller == layout.progressor]
    progressor_calls = [module_name(agent, called) for called, _ in from_progressor]
    row: dict[str, Any] = {"episode": int(agent.episode)}
    for j, value in enumerate(result.progress[0].tolist()):
        row[f"intrinsic_reward_{j}"] = repr(value)
    row["progressor_calls"] = ";".join(progressor_calls)
    row["explorer_calls"] = progressor_calls.count("X")
    row["explorer_steps"] = sum(steps for called, steps in from_progressor
                                if called == layout.explorer)
    greedy = int(agent.policy[0, agent.layout.progressor, record.start_state])
    row["progressor_greedy"] = module_name(agent, agent.layout.module_of_action(greedy))
    row["states_visited"] = len(set(record.visited))
    row["furthest_state"] = max(record.visited) if record.visited else -1
    row["furthest_so_far"] = furthest_so_far
    abstractor = agent.abstractor
    if isinstance(abstractor, EqualDivision):
        row["boundaries"] = ";".join(repr(b) for b in abstractor.boundaries().tolist())
    else:
        row["boundaries"] = ""
    if env in FINGER_ENVS:
        counts = [record.clusters.count(j) for j in range(agent.config.k)]
        row["cluster_counts"] = ";".join(str(c) for c in counts)
        row["inskill_names"] = ";".join(names or [])
    for m, iterations in enumerate(result.lspi.iterations[0].tolist()):
        row[f"lspi_iterations_{m}"] = iterations
    return row


def inskill_classes(agent: CuriousAgent, world: World) -> list[str] | None:
    """On the finger, each inSkill's nearest scripted movement class (free, tap, slide) by
    its cluster centre; None elsewhere."""
    observer = getattr(world, "observer", None)
    if observer is None or agent.abstractor is None:
        return None
    return nearest_movements(agent.abstractor.centres(), observer.movement_references)[0]


def _setup_line(config: RunConfig) -> str | None:
    """What the start-up of a run does before its first episode, if it takes a while."""
    if config.env not in FINGER_ENVS:
        return None
    connect = "connecting to the finger, then " if config.env == "finger-hw" else ""
    return (f"setting up: {connect}recording the calibration on {config.finger.surface} "
            f"({config.finger.calibration_repetitions} scripted repetitions of free, tap and "
            f"slide) to choose the channels and the references ...")


def explore(config: RunConfig, run_dir: Path, *, resume: bool = False, quiet: bool = True,
            keep: int = DEFAULT_KEEP) -> CuriousAgent:
    """Run (or continue) curious exploration in the run folder ``run_dir`` (locked for the
    run, see :mod:`tactile_rl.trainers.run`); returns the trained agent.

    Args:
        config: the run (on resume: the saved one, ``episodes`` and ``hardware`` aside).
        run_dir: the run folder; a new run needs one that holds no run.
        resume: continue from ``last.pt``.
        quiet: no progress bar and no set-up line.
        keep: periodic checkpoints kept besides ``last.pt``.

    Raises:
        HardwareStopError: on the real finger, an unrecoverable fault or Ctrl-C stopped the
            run cleanly (motors disabled, ``last.pt`` at the last completed episode).
        RunInterrupted: Ctrl-C elsewhere (``last.pt`` at the last checkpoint).
        RunFolderError: the folder cannot be used as asked (in use, holds another run, ...).
    """
    check_keep(keep)
    with open_run(run_dir, resume=resume) as folder:
        checkpoint: dict[str, Any] | None = None
        if resume:
            checkpoint = load_checkpoint(folder.last)
            require_kind(checkpoint, folder.last, (EXPLORATION,), "explore --resume")
            saved = RunConfig.from_dict(checkpoint["config"]).to_dict()
            wanted = config.to_dict()
            for free in ("episodes", "hardware"):  # a resume may change these
                saved.pop(free), wanted.pop(free)
            check_same_config(folder, saved, wanted)
            check_budget(folder, int(checkpoint["episode"]), config.episodes)
        return _explore(config, folder, checkpoint, quiet, keep)


def _explore(config: RunConfig, folder: RunFolder, checkpoint: dict[str, Any] | None,
             quiet: bool, keep: int) -> CuriousAgent:
    run_dir = folder.path
    with contextlib.ExitStack() as stack:
        if config.env == "finger-hw":
            stack.enter_context(run_log(run_dir))  # from the calibration on
        setup = None if quiet else _setup_line(config)
        if setup:
            print(setup, flush=True)
        agent, world = build(config, run_dir)
        monitor = None
        if isinstance(world, HardwareFingerWorld):
            checkpointed = None if checkpoint is None else int(checkpoint["episode"])
            monitor = HardwareMonitor(world, run_dir, checkpointed)
            stack.callback(monitor.close)  # DI and release however the run ends, logged
        rows: list[dict[str, str]] = []
        fields = metric_fields(agent, config.env)
        if checkpoint is not None:
            rows = metrics_up_to(folder, int(checkpoint["episode"]), fields)
            agent.load_state_dict(checkpoint["agent"])
            world.load_state_dict(checkpoint["world"])
        write_config(folder, config.to_dict())
        with MetricsLog(folder, fields, rows) as log:
            _run_episodes(config, agent, world, folder, log, rows, monitor, quiet, keep,
                          None if checkpoint is None else int(checkpoint["episode"]))
    return agent


def _run_episodes(config: RunConfig, agent: CuriousAgent, world: World, folder: RunFolder,
                  log: MetricsLog, rows: list[dict[str, str]], monitor: HardwareMonitor | None,
                  quiet: bool, keep: int, checkpointed: int | None) -> None:
    """The episode loop: a metrics row per episode, checkpoints every ``checkpoint_every``
    (and ``last.pt`` after every episode on the real finger)."""
    furthest = max((int(r["furthest_so_far"]) for r in rows), default=-1)
    remaining = range(int(agent.episode), config.episodes)
    try:
        # Named by its folder (where it goes); none when nothing is left to run.
        for _ in tqdm(remaining, disable=quiet or not remaining, desc=folder.path.name,
                      unit="episode"):
            guard = (monitor.episode(int(agent.episode) + 1) if monitor is not None
                     else contextlib.nullcontext())
            with guard:
                result = agent.run_episode(world)
            furthest = max(furthest, int(result.record.visited[0].max()))
            row = metrics_row(agent, result, furthest, config.env,
                              inskill_classes(agent, world))
            if monitor is not None:
                row.update(monitor.last_counters)
            log.append(row)
            episode = int(agent.episode)
            periodic = episode % config.checkpoint_every == 0 or episode == config.episodes
            if periodic or monitor is not None:
                payload = {"config": config.to_dict(), "agent": agent.state_dict(),
                           "world": world.state_dict(), "episode": episode,
                           "abstractor": getattr(agent.abstractor, "kind", None)}
                save_run_checkpoint(folder, payload, episode, periodic=periodic, keep=keep)
                checkpointed = episode
                if monitor is not None:
                    monitor.checkpointed(episode)
    except KeyboardInterrupt:
        raise RunInterrupted(int(agent.episode) + 1, folder.path, checkpointed) from None


def config_from_args(args: argparse.Namespace) -> RunConfig:
    finger_env = args.env in FINGER_ENVS
    model_overrides = overrides_from_args(args, ModelConfig)
    model = ModelConfig.finger(**model_overrides) if finger_env else ModelConfig(**model_overrides)
    k = args.inskills if args.inskills is not None else (5 if finger_env else 4)
    if k < 1:
        raise ValueError(f"--inskills must be >= 1 for curious exploration (it learns the "
                         f"inSkills), got {k}; `tactile-rl exploit --inskills 0` runs a task "
                         f"without them")
    agent_values = {"k": k, "model": model, **overrides_from_args(args, AgentConfig)}
    agent = AgentConfig.finger(**agent_values) if finger_env else AgentConfig(**agent_values)
    if args.literal:
        agent = agent.literal()
    chain_overrides = overrides_from_args(args, ChainWalkConfig)
    finger_overrides = overrides_from_args(args, FingerWorldConfig)
    link_overrides = overrides_from_args(args, HardwareLink)
    if finger_env and chain_overrides:
        raise ValueError(f"{', '.join(sorted(chain_overrides))}: chain-walk fields, but "
                         f"--env is {args.env}")
    if not finger_env and finger_overrides:
        raise ValueError(f"{', '.join(sorted(finger_overrides))}: finger fields, but --env is "
                         f"{args.env} (pass --env finger-sim)")
    simulation_only = sorted(set(finger_overrides) & set(FingerWorldConfig.SIMULATION_FIELDS))
    if args.env == "finger-hw" and simulation_only:
        raise ValueError(f"{', '.join(simulation_only)}: simulated-finger fields, but --env is "
                         f"finger-hw (the real finger's primitives are set by its motors' "
                         f"current limits)")
    if args.env != "finger-hw" and link_overrides:
        flags = ", ".join("--" + name.replace("_", "-") for name in sorted(link_overrides))
        raise ValueError(f"{flags}: real-finger options, but --env is {args.env} (pass "
                         f"--env finger-hw)")
    if finger_env and args.quick:
        finger_overrides.setdefault("calibration_repetitions", QUICK_CALIBRATION_REPETITIONS)
    episodes = args.episodes
    if episodes is None:
        episodes = QUICK_EPISODES if args.quick else (100 if finger_env else 200)
    every = args.checkpoint_every
    if every is None:
        every = 25 if finger_env else 50
    return RunConfig(env=args.env, episodes=episodes, seed=args.seed, checkpoint_every=every,
                     agent=agent, chain_walk=ChainWalkConfig(**chain_overrides),
                     finger=FingerWorldConfig(**finger_overrides),
                     hardware=HardwareLink(**link_overrides), abstractor=args.abstractor or "")


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    run_dir = args.run_dir or RUNS_ROOT / config.default_name()
    if args.resume and args.episodes is None:  # continue to the run's own budget
        episodes = saved_episodes(run_dir)
        if episodes is not None:
            config = dataclasses.replace(config, episodes=episodes)
    torch.manual_seed(config.seed)  # nothing should draw from it; seeded in case a library does
    if config.env in FINGER_ENVS:
        # small solves and windows: threads only contend (docs/design.md#threads)
        torch.set_num_threads(1)
    try:
        agent = explore(config, run_dir, resume=args.resume, quiet=args.quiet,
                        keep=args.keep_checkpoints)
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
    if config.env in FINGER_ENVS:
        agent_config = config.agent
        stable = stabilisation(rows, agent_config.k, agent_config.r_x,
                               agent_config.tau_e)["explorer_takeover_from"]
        print(f"{len(rows)} episodes in {run_dir} ({config.finger.surface}, "
              f"{config.abstractor_kind}); "
              + (f"the explorer took over (the inSkills stabilised) from episode {stable}"
                 if stable is not None else
                 "the inSkills did not stabilise (the explorer did not take over)")
              + f"; last checkpoint {run_dir / 'last.pt'} (episode {int(agent.episode)})")
        if config.env == "finger-hw":
            totals = {name: sum(int(r[name]) for r in rows) for name in counter_columns()}
            print("hardware counters over the run's episodes: "
                  + " ".join(f"{k}={v}" for k, v in totals.items() if v)
                  + f" (per episode: metrics.csv; log: {run_dir / 'hardware.log'})")
        return 0
    if config.family == "gym":  # the highest state index reached (no chain to cover)
        furthest = max((int(r["furthest_so_far"]) for r in rows), default=-1)
        reached = f"the highest state index reached was {furthest} of {agent.n_states - 1}"
    else:
        covered = coverage_episode(rows, config.chain_walk.n_states)
        reached = (f"the whole chain was first reached in episode {covered}"
                   if covered is not None else "the whole chain was not reached")
    print(f"{len(rows)} episodes in {run_dir}; {reached}; last checkpoint "
          f"{run_dir / 'last.pt'} (episode {int(agent.episode)})")
    return 0
