"""Curious exploration on gymnasium envs the project did not write (``--env gym:<ID>``).

For each env and seed, a curious agent (k inSkills over equal divisions of the state index,
the explorer, the progressor) explores for a number of episodes through TorchRL's ``GymEnv``.
Reported per run: how many states were reached and by which episode, the explorer's share of
the steps over the last 50 episodes, and the skills
found: for each inSkill, the probability under the learned model that its greedy policy,
started in the env's start state, produces its own cluster (arrives in its index region)
within tau_z decisions. Writes ``gym-study.json``.

Run: ``tactile-rl reproduce gym-study [--envs ID ...] [--seeds 0 1 2] [--episodes 200]``.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.trainers import run_loop
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.exploration import exploration_spec
from tactile_rl.trainers.options.figures import gym_study_arguments as add_arguments
from tactile_rl.trainers.run_config import RunConfig


def reach_probability(agent: CuriousAgent, module: int, start: int, horizon: int) -> float:
    """The model's probability that inSkill ``module``'s greedy policy, from ``start``, arrives
    in its cluster's region within ``horizon`` decisions (a call counts as one)."""
    assert isinstance(agent.abstractor, EqualDivision)
    edges = agent.abstractor.boundaries().reshape(-1).tolist()  # one agent: [k + 1]
    S = agent.n_states
    region = np.array([edges[module] <= s < edges[module + 1] for s in range(S)])
    p = agent.model.p[0].numpy()  # [S, A, S]
    greedy = agent.policy[0, module].numpy()
    transition = p[np.arange(S), greedy]  # [S, S]
    transition[transition.sum(axis=1) == 0, :] = 0.0  # untried: no known way on
    mass = np.zeros(S)
    mass[start] = 1.0
    reached = 0.0
    for _ in range(horizon):
        mass = mass @ transition
        reached += float(mass[region].sum())
        mass[region] = 0.0
    return reached


def one_run(env_id: str, seed: int, episodes: int, k: int) -> dict[str, Any]:
    """One exploration of ``env_id`` (the one run loop, in memory) and what it found."""
    config = RunConfig(env=f"gym:{env_id}", episodes=episodes, seed=seed,
                       checkpoint_every=episodes, agent=AgentConfig(k=k))
    done = run_loop.run(exploration_spec(config))
    agent, rows = done.agent, done.rows
    covered = [int(r["states_covered"]) for r in rows]
    last = rows[-min(50, episodes):]
    start = _start_state(done)
    skills = [round(reach_probability(agent, j, start, agent.config.tau_z), 3)
              for j in range(k)]
    return {"env": env_id, "seed": seed, "episodes": episodes, "n_states": agent.n_states,
            "states_reached": covered[-1], "all_reached_in_episode": covered.index(covered[-1]) + 1,
            "start_state": start, "inskill_reach_probability": skills,
            "explorer_share_last_50": sum(int(r["explorer_steps"]) for r in last)
            / (len(last) * agent.config.tau_e)}


def _start_state(done: run_loop.Run) -> int:
    """The state the env's episodes start in (its reset's)."""
    return int(done.world.reset(np.zeros(1, dtype=np.int64)).state[0])


def run(args: argparse.Namespace) -> int:
    envs, seeds, episodes = args.envs, args.seeds, args.episodes
    if args.quick:
        envs, seeds, episodes = envs[:1], seeds[:1], 5
    results = []
    for env_id in envs:
        for seed in seeds:
            result = one_run(env_id, seed, episodes, args.inskills)
            results.append(result)
            print(f"{env_id} seed {seed}: {result['states_reached']}/{result['n_states']} "
                  f"states reached (all of them by episode "
                  f"{result['all_reached_in_episode']}); inSkills reach their regions "
                  f"from the start with p = {result['inskill_reach_probability']}",
                  flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "gym-study.json"
    path.write_text(json.dumps({"runs": results}, indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
