"""``tactile-rl explore``: curious exploration runs with checkpoints and exact resume.

A run directory (default ``checkpoints/runs/<env>-k<k>-seed<seed>``) holds ``config.json``,
``metrics.csv`` (one row per episode), ``checkpoint-<episode>.pt`` every
``--checkpoint-every`` episodes and ``last.pt``. ``--resume`` continues from ``last.pt``
bit-exactly: the agent, its generator, the abstractor, the model and the world's generator are
all in the checkpoint, and metrics rows written after it are dropped before continuing.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from envs.chain_walk import ChainWalkConfig
from envs.chain_world import ChainWalkWorld
from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent, EpisodeResult
from tactile_rl.config import ModelConfig
from trainers.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from trainers.config_cli import add_config_arguments, overrides_from_args

ENVS = ("chain-walk",)
RUNS_ROOT = Path("checkpoints/runs")


@dataclass(frozen=True)
class RunConfig:
    """What a run is: the env, the agent and the budget."""

    env: str = "chain-walk"
    episodes: int = 200
    seed: int = 0
    checkpoint_every: int = 50
    agent: AgentConfig = dataclasses.field(default_factory=AgentConfig)
    chain_walk: ChainWalkConfig = dataclasses.field(default_factory=ChainWalkConfig)

    def __post_init__(self) -> None:
        if self.env not in ENVS:
            raise ValueError(f"env must be one of {', '.join(ENVS)}; got {self.env!r}")
        for name in ("episodes", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")

    def default_name(self) -> str:
        return f"{self.env}-k{self.agent.k}-seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RunConfig:
        agent = dict(values["agent"])
        agent["model"] = ModelConfig(**agent["model"])
        chain = dict(values["chain_walk"])
        chain["goal_states"] = tuple(chain["goal_states"])
        return cls(**{**values, "agent": AgentConfig(**agent),
                      "chain_walk": ChainWalkConfig(**chain)})


def build(config: RunConfig) -> tuple[CuriousAgent, ChainWalkWorld]:
    """The agent and its world for a run (seeded from ``config.seed``)."""
    world = ChainWalkWorld(config.chain_walk, seed=config.seed)
    abstractor = EqualDivision(config.agent.k)
    agent = CuriousAgent(world.n_states, world.n_primitives, config.agent, abstractor,
                         seed=config.seed + 1_000_003)
    return agent, world


METRIC_FIELDS_FIXED = ("episode", "progressor_calls", "explorer_calls", "progressor_greedy",
                       "states_visited", "furthest_state", "furthest_so_far", "boundaries")


def metric_fields(agent: CuriousAgent) -> list[str]:
    k, n_modules = agent.config.k, agent.layout.n_modules
    return (["episode"] + [f"intrinsic_reward_{j}" for j in range(k)]
            + list(METRIC_FIELDS_FIXED[1:]) + [f"lspi_iterations_{m}" for m in range(n_modules)])


def module_name(agent: CuriousAgent, module: int) -> str:
    layout = agent.layout
    if module < layout.k:
        return f"I{module + 1}"
    if module == layout.explorer:
        return "X"
    if module == layout.progressor:
        return "G"
    return f"E{module - layout.k - 1}"


def metrics_row(agent: CuriousAgent, result: EpisodeResult, furthest_so_far: int) -> dict:
    record = result.record
    progressor_calls = [module_name(agent, called) for caller, called, _, _ in record.calls
                        if caller == agent.layout.progressor]
    row: dict[str, Any] = {"episode": int(agent.episode)}
    for j, value in enumerate(result.progress.tolist()):
        row[f"intrinsic_reward_{j}"] = repr(value)
    row["progressor_calls"] = ";".join(progressor_calls)
    row["explorer_calls"] = progressor_calls.count("X")
    start = record.state[0] if record.state else 0  # the episode's start state
    greedy = int(agent.policy[agent.layout.progressor, start])
    row["progressor_greedy"] = module_name(agent, agent.layout.module_of_action(greedy))
    row["states_visited"] = len(set(record.visited))
    row["furthest_state"] = max(record.visited) if record.visited else -1
    row["furthest_so_far"] = furthest_so_far
    abstractor = agent.abstractor
    if isinstance(abstractor, EqualDivision):
        row["boundaries"] = ";".join(repr(b) for b in abstractor.boundaries().tolist())
    else:
        row["boundaries"] = ""
    for m, iterations in enumerate(result.lspi.iterations.tolist()):
        row[f"lspi_iterations_{m}"] = iterations
    return row


def read_metrics(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def explore(config: RunConfig, run_dir: Path, *, resume: bool = False,
            quiet: bool = True) -> CuriousAgent:
    """Run (or continue) curious exploration; returns the trained agent."""
    agent, world = build(config)
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics_path = run_dir / "metrics.csv"
    last = run_dir / "last.pt"
    fields = metric_fields(agent)
    rows: list[dict[str, str]] = []
    if resume:
        checkpoint = load_checkpoint(last)
        saved = RunConfig.from_dict(checkpoint["config"])
        if dataclasses.replace(saved, episodes=config.episodes) != config:
            raise CheckpointError(f"{last} was made with another configuration; resume with "
                                  f"the saved one (see {run_dir / 'config.json'})")
        agent.load_state_dict(checkpoint["agent"])
        world.load_state_dict(checkpoint["world"])
        rows = read_metrics(metrics_path)[: int(agent.episode)]
    elif last.exists():
        raise FileExistsError(f"{run_dir} already holds a run: pass --resume to continue it, "
                              f"or choose another --run-dir")
    (run_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    furthest = max((int(r["furthest_so_far"]) for r in rows), default=-1)
    with metrics_path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
        handle.flush()
        remaining = range(int(agent.episode), config.episodes)
        for _ in tqdm(remaining, disable=quiet, desc=config.default_name(), unit="episode"):
            result = agent.run_episode(world)
            furthest = max(furthest, max(result.record.visited, default=-1))
            writer.writerow(metrics_row(agent, result, furthest))
            handle.flush()
            episode = int(agent.episode)
            if episode % config.checkpoint_every == 0 or episode == config.episodes:
                payload = {"config": config.to_dict(), "agent": agent.state_dict(),
                           "world": world.state_dict(), "episode": episode,
                           "abstractor": getattr(agent.abstractor, "kind", None)}
                save_checkpoint(run_dir / f"checkpoint-{episode}.pt", payload)
                save_checkpoint(last, payload)
    return agent


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env", default="chain-walk", choices=ENVS)
    parser.add_argument("--inskills", type=int, default=4, help="k, the number of inSkills")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--checkpoint-every", type=int, default=50)
    parser.add_argument("--run-dir", type=Path, default=None,
                        help="default: checkpoints/runs/<env>-k<k>-seed<seed>")
    parser.add_argument("--resume", action="store_true", help="continue from last.pt")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--literal", action="store_true",
                        help="the literal reading of the paper (DESIGN 2.0) instead of the "
                             "pinned choices")
    add_config_arguments(parser, AgentConfig, skip=("k",), title="agent (Table 1)")
    add_config_arguments(parser, ModelConfig, title="Markov model (Table 1)")
    add_config_arguments(parser, ChainWalkConfig, title="chain walk")


def config_from_args(args: argparse.Namespace) -> RunConfig:
    model = ModelConfig(**overrides_from_args(args, ModelConfig))
    agent = AgentConfig(**{"k": args.inskills, "model": model,
                           **overrides_from_args(args, AgentConfig)})
    if args.literal:
        agent = agent.literal()
    chain = ChainWalkConfig(**overrides_from_args(args, ChainWalkConfig))
    return RunConfig(env=args.env, episodes=args.episodes, seed=args.seed,
                     checkpoint_every=args.checkpoint_every, agent=agent, chain_walk=chain)


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    run_dir = args.run_dir or RUNS_ROOT / config.default_name()
    torch.manual_seed(config.seed)  # nothing should draw from it; seeded in case a library does
    agent = explore(config, run_dir, resume=args.resume, quiet=args.quiet)
    rows = read_metrics(run_dir / "metrics.csv")
    covered = next((int(r["episode"]) for r in rows
                    if int(r["furthest_so_far"]) == config.chain_walk.n_states - 1), None)
    print(f"{len(rows)} episodes in {run_dir}; whole chain first reached in episode "
          f"{covered if covered is not None else 'never'}; last checkpoint "
          f"{run_dir / 'last.pt'} (episode {int(agent.episode)})")
    return 0
