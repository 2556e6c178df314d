"""What the inSkills found on a continuous observation: their greedy rollouts, whether each
reaches its own cluster, and a picture of the observation plane (MountainCar's position and
velocity) coloured by cluster with the rollouts drawn on it (docs/continuous-envs.md).

A rollout of inSkill j starts from a reset of the env (its own start distribution) and runs
inSkill j greedily (epsilon 0, ties drawn from a stream of the rollouts' own, untried actions
not preferred) through the engine's call stack, for at most tau_z steps: it *reaches* its
cluster when the inSkills' abstractor labels an observation j within them, which is when the
inSkill ends by its own termination (docs/design.md#call-stack). A rollout also stops where
the env itself ends its episode (a goal, a time limit). All members of the world roll out
together; the figures are member ``member``'s.

The rollouts leave the run as it was: the world's state (its generators, its state
abstraction) is saved before and restored after, the agent is only read, so a run continues
bit-exactly after them. Call them between episodes (after ``run_episode``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tactile_rl.abstractors import Abstractor, PerAgentAbstractor
from tactile_rl.agent import CuriousAgent
from tactile_rl.agent.engine import EpisodeRunner
from tactile_rl.agent.streams import UniformStreams
from tactile_rl.agent.torchrl_world import TorchRLWorld
from tactile_rl.atomic import atomic_path

ROLLOUT_SEED = 7_340_033
"""The seed of the rollouts' tie-breaking streams (member b: this + b)."""


@dataclass
class Rollout:
    """One greedy rollout of one inSkill by one member."""

    observations: np.ndarray
    """``[T + 1, D]`` the observations, from the reset on."""
    states: list[int]
    """The abstract (model) states after every step."""
    reached: bool
    """Whether the inSkill's own cluster occurred within tau_z steps."""


@dataclass
class InSkillSuccess:
    """How often inSkill ``inskill``'s greedy rollouts reach its own cluster."""

    inskill: int
    success: float
    """The fraction of rollouts that reached the cluster within tau_z steps."""
    rollouts: int
    states_reached: list[int]
    """The abstract states its rollouts visited, sorted."""


def _member(abstractor: Abstractor, member: int) -> Abstractor:
    return abstractor.member(member) if isinstance(abstractor, PerAgentAbstractor) else abstractor


def greedy_rollouts(agent: CuriousAgent, world: TorchRLWorld, rollouts: int = 5,
                    member: int = 0) -> list[list[Rollout]]:
    """``rollouts`` greedy rollouts of every inSkill (``[k][rollouts]``) by member ``member``.

    Raises:
        ValueError: the agent has no inSkills, or the world is not the agent's.
    """
    if agent.abstractor is None or agent.config.k == 0:
        raise ValueError("the agent has no inSkills (k = 0): nothing to roll out")
    B = world.batch_size
    if agent.size != B or not 0 <= member < B:
        raise ValueError(f"the world has {B} members and the agent {agent.size}; member "
                         f"{member} asked for")
    config = dataclasses.replace(agent.config, tau_e=agent.config.tau_z)
    runner = EpisodeRunner(agent.layout, config, B)
    q = agent.q.numpy()
    tried = np.ones((B, agent.n_states, agent.layout.n_actions), dtype=np.bool_)
    streams = UniformStreams([ROLLOUT_SEED + b for b in range(B)])
    key = agent.sensor_key
    saved = world.state_dict()
    result: list[list[Rollout]] = []
    try:
        for j in range(agent.config.k):
            result.append([_one_rollout(runner, world, j, q, tried, streams, agent, key, member)
                           for _ in range(rollouts)])
    finally:
        world.load_state_dict(saved)
    return result


def _one_rollout(runner: EpisodeRunner, world: TorchRLWorld, j: int, q: np.ndarray,
                 tried: np.ndarray, streams: UniformStreams, agent: CuriousAgent, key: str,
                 member: int) -> Rollout:
    B = world.batch_size
    first = world.reset(np.arange(B))
    path = [first.observation[key][member].numpy().astype(np.float64).reshape(-1)]
    states: list[int] = []
    runner.begin(j, q, tried.copy(), 0.0, streams, agent.abstractor, first.state, key,
                 agent.learn_key)
    reached = False
    while not runner.done:
        step = world.step(runner.next_action())
        ended = runner.observe(step)
        path.append(step.observation[key][member].numpy().astype(np.float64).reshape(-1))
        states.append(int(step.state[member]))
        reached = int(runner.record.clusters[member, runner.t - 1]) == j
        if reached or member in ended or step.next_start is not None:
            break  # its cluster, a tau_z ending, or the env's own episode end
        if ended.size:  # another member's inSkill ended: start it again (not recorded)
            runner.restart(ended, world.reset(ended).state)
    return Rollout(observations=np.stack(path), states=states, reached=reached)


def success_of(runs: list[list[Rollout]]) -> list[InSkillSuccess]:
    """:class:`InSkillSuccess` of each inSkill's rollouts (``[k][rollouts]``)."""
    return [InSkillSuccess(inskill=j, success=sum(r.reached for r in rs) / len(rs),
                           rollouts=len(rs),
                           states_reached=sorted({s for r in rs for s in r.states}))
            for j, rs in enumerate(runs)]


def inskill_success(agent: CuriousAgent, world: TorchRLWorld, rollouts: int = 10,
                    member: int = 0) -> list[InSkillSuccess]:
    """Per inSkill, the fraction of ``rollouts`` greedy rollouts from the env's start that
    reach its own cluster within tau_z steps, and the abstract states they visited."""
    return success_of(greedy_rollouts(agent, world, rollouts, member))


def _plane_bounds(world: TorchRLWorld, runs: list[list[Rollout]]) -> np.ndarray:
    """``[2, 2]`` (low row, high row): the observation space's bounds, or where they are not
    finite the rollouts' range with a margin."""
    points = np.concatenate([r.observations for rs in runs for r in rs])
    low_seen, high_seen = points.min(axis=0), points.max(axis=0)
    margin = 0.1 * np.maximum(high_seen - low_seen, 1e-6)
    bounds = np.stack([low_seen - margin, high_seen + margin])
    space: Any = getattr(world.state_spec, "space", None)
    if hasattr(space, "low") and hasattr(space, "high"):
        box = np.stack([np.asarray(space.low, dtype=np.float64).reshape(-1, 2)[0],
                        np.asarray(space.high, dtype=np.float64).reshape(-1, 2)[0]])
        bounds = np.where(np.isfinite(box), box, bounds)
    return bounds


def observation_dims(world: TorchRLWorld) -> int:
    """The length of the world's continuous state observation; 0 for a discrete one. The
    picture applies where this is 2."""
    return int(world.state_spec.shape[-1]) if world.state_abstraction is not None else 0


def draw_abstraction(agent: CuriousAgent, world: TorchRLWorld, path: str | Path,
                     rollouts: int = 5, member: int = 0, resolution: int = 200,
                     title: str | None = None,
                     axis_names: tuple[str, str] = ("position", "velocity"),
                     ) -> list[InSkillSuccess]:
    """Draw the 2-D observation plane coloured by the inSkills' cluster, the state
    abstraction's state boundaries as thin lines, and each inSkill's greedy rollouts from the
    env's start (a circle where a rollout reached its cluster, a cross where it did not);
    written atomically to ``path`` (PNG). Returns the rollouts' :class:`InSkillSuccess`.

    Raises:
        ValueError: the observation is not continuous and 2-dimensional, or the agent has no
            inSkills.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    dims = observation_dims(world)
    if dims != 2:
        raise ValueError(f"the picture needs a continuous 2-dimensional observation (such as "
                         f"MountainCar-v0's position and velocity), this world's is "
                         f"{f'{dims}-dimensional' if dims else 'discrete'}")
    runs = greedy_rollouts(agent, world, rollouts, member)
    bounds = _plane_bounds(world, runs)
    xs = np.linspace(bounds[0, 0], bounds[1, 0], resolution)
    ys = np.linspace(bounds[0, 1], bounds[1, 1], resolution)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    plane = torch.from_numpy(grid).float()
    assert agent.abstractor is not None
    clusters = _member(agent.abstractor, member)(plane).numpy().reshape(resolution, resolution)
    k = agent.config.k
    colours = plt.get_cmap("tab10")(np.arange(k) % 10)
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    extent = (bounds[0, 0], bounds[1, 0], bounds[0, 1], bounds[1, 1])
    ax.imshow(clusters, origin="lower", extent=extent, aspect="auto",
              cmap=ListedColormap(colours * [1, 1, 1, 0.35]), vmin=-0.5, vmax=k - 0.5,
              interpolation="nearest")
    if world.state_abstraction is not None:  # a pixel whose state differs from a neighbour's
        states = _member(world.state_abstraction, member)(plane).numpy()
        states = states.reshape(resolution, resolution)
        edge = np.zeros(states.shape, dtype=bool)
        edge[:, 1:] |= states[:, 1:] != states[:, :-1]
        edge[1:, :] |= states[1:, :] != states[:-1, :]
        ax.imshow(np.where(edge, 1.0, np.nan), origin="lower", extent=extent, aspect="auto",
                  cmap=ListedColormap(["0.35"]), interpolation="nearest")
    for j, runs_j in enumerate(runs):
        for n, rollout in enumerate(runs_j):
            points = rollout.observations
            ax.plot(points[:, 0], points[:, 1], "-", color=colours[j], lw=1.2,
                    label=f"I{j + 1}" if n == 0 else None)
            ax.plot(*points[-1], "o" if rollout.reached else "x", color=colours[j], ms=6,
                    mec="black", mew=0.6)
            ax.plot(*points[0], ".", color="black", ms=3)
    ax.set_xlim(bounds[0, 0], bounds[1, 0])
    ax.set_ylim(bounds[0, 1], bounds[1, 1])
    ax.set_xlabel(axis_names[0])
    ax.set_ylabel(axis_names[1])
    ax.set_title(title or f"inSkills' clusters (colours), {world.n_states} abstract states "
                          f"(lines), greedy rollouts (o: reached its cluster, x: not)",
                 fontsize=9)
    _save(fig, ax, path)
    return success_of(runs)


def draw_projected_abstraction(agent: CuriousAgent, world: TorchRLWorld, path: str | Path,
                               rollouts: int = 5, member: int = 0) -> list[InSkillSuccess]:
    """For an observation of more than 2 values (Acrobot's 6, CartPole's 4): each inSkill's
    greedy rollouts from the env's start, projected on the two principal components of all
    the rollouts' observations, every observation coloured by the inSkills' cluster it falls
    in (a circle where a rollout reached its own cluster, a cross where it did not); written
    atomically to ``path`` (PNG). Returns the rollouts' :class:`InSkillSuccess`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if observation_dims(world) < 2:
        raise ValueError("the projected picture needs a continuous observation of 2 or more "
                         "values")
    assert agent.abstractor is not None
    runs = greedy_rollouts(agent, world, rollouts, member)
    points = np.concatenate([r.observations for rs in runs for r in rs]).astype(np.float64)
    centre = points.mean(axis=0)
    scale = points.std(axis=0)
    scale[scale == 0] = 1.0
    _, _, axes = np.linalg.svd((points - centre) / scale, full_matrices=False)
    basis = axes[:2].T  # [D, 2]

    def project(values: np.ndarray) -> np.ndarray:
        return ((values - centre) / scale) @ basis

    k = agent.config.k
    colours = plt.get_cmap("tab10")(np.arange(k) % 10)
    labels = _member(agent.abstractor, member)(torch.from_numpy(points).float()).numpy()
    flat = project(points)
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    ax.scatter(flat[:, 0], flat[:, 1], c=colours[labels], s=9, alpha=0.5, lw=0)
    for j, runs_j in enumerate(runs):
        for n, rollout in enumerate(runs_j):
            line = project(rollout.observations.astype(np.float64))
            ax.plot(line[:, 0], line[:, 1], "-", color=colours[j], lw=1.0,
                    label=f"I{j + 1}" if n == 0 else None)
            ax.plot(*line[-1], "o" if rollout.reached else "x", color=colours[j], ms=6,
                    mec="black", mew=0.6)
    ax.set_xlabel("first principal component (standardised observations)")
    ax.set_ylabel("second principal component")
    ax.set_title(f"inSkills' greedy rollouts, observations coloured by the inSkills' cluster "
                 f"({points.shape[1]} values projected; o: reached its cluster, x: not)",
                 fontsize=8)
    _save(fig, ax, path)
    return success_of(runs)


def _save(fig: Any, ax: Any, path: str | Path) -> None:
    """The inSkills' legend, then the figure written atomically to ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    ax.legend(loc="upper left", fontsize=8, title="inSkill", title_fontsize=8)
    fig.tight_layout()
    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
