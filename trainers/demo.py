"""``tactile-rl demo``: the main job on the simulated finger, then where its figures are.

By default (sections 3.2.2-3.2.3 of the paper):

1. curious exploration of the simulated finger on the coarse textile (5 inSkills, 100
   episodes, seed 0; its run, with checkpoints and metrics, goes to ``./runs/``,
   and a second ``demo`` reuses it);
2. Figures 9 and 10 of that run in ``figures/``: each inSkill's intrinsic reward over the
   episodes, and its cluster's mean spectrum with its Q-values and greedy actions;
3. the surface-classification task from the released skill set
   ``checkpoints/pretrained/finger-coarse-textile.pt`` (10 episodes).

``--chain-walk`` runs curious exploration of the chain walk instead (k = 4, 200 episodes,
Figures 3 and 4). ``--random-walk`` runs the earliest, model-only demo:

The random walk runs through the TorchRL env (``ChainWalkEnv.rollout`` with a seeded random
policy); its transitions update an :class:`AugmentedMarkovModel` whose one tracked module
is the goal task's exSkill: rewarded by the env's external reward for arriving in the paper's
states 16..20, and terminating there (docs/design.md#module-problems). LSPI's fast path on that
model gives the greedy policy, printed state by state. The task never acts inside the goal
region (it ends on arrival), so those states print ``G``.
"""

from __future__ import annotations

import argparse

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn

from tactile_rl.config import ModelConfig
from tactile_rl.envs.chain_walk import ACTION_NAMES, ChainWalkConfig, ChainWalkEnv
from tactile_rl.lspi import solve_model
from tactile_rl.markov_model import AugmentedMarkovModel
from tactile_rl.trainers import exploit
from tactile_rl.trainers.experiments import fig3, fig4, fig9, fig10
from tactile_rl.trainers.experiments.chain_walk_run import trained_run
from tactile_rl.trainers.locations import released_skill_set
from tactile_rl.trainers.options.figures import add_finger_run_arguments
from tactile_rl.trainers.run import read_metrics
from tactile_rl.trainers.run_summary import coverage_episode

SURFACE = "coarse-textile"
SKILLS = released_skill_set(f"finger-{SURFACE}")

ARROWS = {"left": "<", "right": ">"}


class RandomActions(nn.Module):
    """A uniform random policy drawing from its own generator (rollout's default would use
    torch's global RNG)."""

    def __init__(self, n_actions: int, seed: int) -> None:
        super().__init__()
        self.n_actions = n_actions
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return torch.randint(self.n_actions, state.shape, generator=self.generator)


def random_walk(steps: int, seed: int, config: ChainWalkConfig) -> TensorDictBase:
    env = ChainWalkEnv(config, seed=seed)
    policy = TensorDictModule(RandomActions(2, seed + 1), in_keys=["state"], out_keys=["action"])
    return env.rollout(steps, policy=policy, break_when_any_done=False)


def solve_goal_task(steps: int = 2000, seed: int = 0, episode_length: int = 25,
                    gamma: float = 0.95) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Returns ``(policy [S], q [S, 2], visits [S])``."""
    config = ChainWalkConfig()
    walk = random_walk(steps, seed, config)
    model = AugmentedMarkovModel(config.n_states, 2, 1, ModelConfig())
    for start in range(0, steps, episode_length):
        chunk = walk[start:start + episode_length]
        model.update_episode({
            "state": chunk["state"], "action": chunk["action"],
            "next_state": chunk["next", "state"],
            "duration": torch.ones(chunk.shape[0], dtype=torch.float64),
            "reward": chunk["next", "reward"].double(),
            "termination": chunk["next", "reward"].double(),  # the exSkill ends at the goal
        })
    result = solve_model(model.p, model.d, model.r, model.z,
                         torch.ones(config.n_states, 2, dtype=torch.bool), gamma=gamma)
    return result.policy[0], result.q[0], model.arrivals()


def run(args: argparse.Namespace) -> int:
    if args.random_walk:
        return run_random_walk(args)
    if args.chain_walk:
        return run_chain_walk(args)
    return run_finger(args)


def run_finger(args: argparse.Namespace) -> int:
    # small solves and windows: threads only contend (docs/design.md#threads)
    torch.set_num_threads(1)
    parser = argparse.ArgumentParser()
    add_finger_run_arguments(parser)
    figure_args = parser.parse_args(["--surface", SURFACE, "--seed", str(args.seed),
                                     "--out", str(args.out)])
    print(f"1. Curious exploration of the simulated finger on the {SURFACE}: 5 inSkills, the "
          f"explorer and the progressor, {figure_args.episodes} episodes (seed {args.seed})")
    fig9.run(figure_args)
    fig10.run(figure_args)
    print(f"2. The surface-classification task with the released skill set {SKILLS}")
    parser = argparse.ArgumentParser()
    exploit.add_arguments(parser)
    run_dir = exploit.default_run_dir("classify-surface", SURFACE, SKILLS, args.seed)
    again = ["--resume"] if (run_dir / "last.pt").is_file() else []  # a second demo reuses it
    exploit.run(parser.parse_args(["--skills", str(SKILLS), "--task", "classify-surface",
                                   "--surface", SURFACE, "--episodes", "10",
                                   "--seed", str(args.seed), "--run-dir", str(run_dir),
                                   *again]))
    print(f"figures: {args.out / 'fig9.png'} (intrinsic reward per inSkill), "
          f"{args.out / 'fig10.png'} (each inSkill's spectrum, Q-values and greedy actions); "
          f"the numbers are beside them as JSON")
    return 0


def run_chain_walk(args: argparse.Namespace) -> int:
    figure_args = argparse.Namespace(inskills=4, episodes=200, seed=args.seed, quick=False,
                                     run_dir=None, out=args.out)
    print("Curious exploration of the chain walk: k = 4 inSkills, 200 episodes "
          f"(seed {args.seed})")
    fig3.run(figure_args)
    fig4.run(figure_args)
    _, config, run_dir = trained_run(figure_args)
    rows = read_metrics(run_dir / "metrics.csv")
    covered = coverage_episode(rows, config.chain_walk.n_states) or "never"
    explorer = sum(r["progressor_greedy"] == "X" for r in rows[-50:])
    print(f"whole chain first reached in episode {covered}; the progressor's greedy choice was "
          f"the explorer in {explorer} of the last 50 episodes")
    print(f"figures: {args.out / 'fig3.png'}, {args.out / 'fig4.png'} (numbers beside them "
          f"as JSON); run: {run_dir}")
    return 0


def run_random_walk(args: argparse.Namespace) -> int:
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    policy, q, visits = solve_goal_task(args.steps, args.seed)
    print(f"Random walk of {args.steps} steps (seed {args.seed}) through ChainWalkEnv; "
          f"goal: arrive in states 16-20.")
    print("state   " + " ".join(f"{s + 1:>4}" for s in range(len(policy))))
    print("visits  " + " ".join(f"{int(v):>4}" for v in visits))
    print("max Q   " + " ".join(f"{v:>4.2f}" for v in q.max(-1).values))
    goal = set(ChainWalkConfig().goal_states)
    shown = ["G" if s in goal else ARROWS[ACTION_NAMES[a]] for s, a in enumerate(policy.tolist())]
    print("policy  " + " ".join(f"{c:>4}" for c in shown))
    outside = [s for s in range(len(policy)) if s not in goal]
    right = sum(int(policy[s]) == 1 for s in outside)
    print(f"greedy policy moves right, toward the goal, in {right} of the {len(outside)} states "
          f"outside it")
    return 0
