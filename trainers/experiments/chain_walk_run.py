"""The exploration run behind Figures 3 and 4: made once, then reused from its run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.trainers.checkpoint import load_checkpoint
from tactile_rl.trainers.exploration import explore
from tactile_rl.trainers.locations import RUNS_ROOT
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.run_factory import build


def trained_run(args: argparse.Namespace) -> tuple[CuriousAgent, RunConfig, Path]:
    """Load the run in ``--run-dir`` if it is complete with this config, else make it."""
    episodes = 20 if args.quick else args.episodes
    config = RunConfig(episodes=episodes, seed=args.seed, checkpoint_every=episodes,
                       agent=AgentConfig(k=args.inskills))
    run_dir = args.run_dir or RUNS_ROOT / f"figures-{config.default_name()}-{episodes}"
    last = run_dir / "last.pt"
    if last.is_file():
        checkpoint = load_checkpoint(last)
        if (RunConfig.from_dict(checkpoint["config"]) == config
                and checkpoint["episode"] == episodes):
            agent, _ = build(config)
            agent.load_state_dict(checkpoint["agent"])
            return agent, config, run_dir
        raise ValueError(f"{run_dir} holds another run; pass another --run-dir")
    return explore(config, run_dir, quiet=False), config, run_dir  # with a bar
