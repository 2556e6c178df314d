"""A gymnasium env as the agent's world, with its abstractors (``--env gym:<ID>``).

:func:`build_gym` makes B members of the env (one per seed, stepped in lockstep through
TorchRL: :class:`tactile_rl.envs.gym.lockstep_env.GymnasiumBatch`) and chooses, from the
observation's space, how they become states and what the inSkills cluster
(docs/continuous-envs.md):

* **Discrete observation** (a ``Discrete`` space, e.g. FrozenLake): the states are the env's
  own state indices; the inSkills' abstractor is ``equal-division`` of the index
  (``EqualDivision(k)``). ``--abstract-states`` is refused (the env has its own states), and so
  is any ``--abstractor`` but ``equal-division``.
* **Continuous observation** (a ``Box``, e.g. MountainCar's position and velocity): a *state
  abstraction* divides the observation into N = ``--abstract-states`` states (default 16; a
  grid the smallest ``n ** D`` >= 16), the RL states of the agent's model:

  - ``kmeans`` (the default): online k-means with N clusters on z-scored observations,
    warm-started from the previous means at every update (``KMeansAbstractor``);
  - ``autoencoder``: k-means with N clusters in an autoencoder's latent space;
  - ``grid``: N equal cells over the observation's box, n per dimension; an unbounded
    dimension (CartPole's velocities) is divided over the range seen so far
    (:mod:`tactile_rl.abstractors.grid`).

  The inSkills' abstractor clusters the same observation into k clusters: z-scored k-means
  for ``kmeans`` and ``grid`` (k grid cells would cut a box into slabs, not events), the
  autoencoder for ``autoencoder``. The state abstraction learns online: at the end of every
  episode, after the agent's model, abstractor and LSPI updates, it updates on that
  episode's observations (``TorchRLWorld.end_episode``); it is in the world's ``state_dict``,
  so a run resumes bit-exactly.

Member b's env is seeded ``seeds[b]``, its inSkills' abstractor ``seeds[b] +
abstractor_seed_offset`` and its state abstraction that plus
:data:`STATE_ABSTRACTION_SEED_SHIFT`: agent b of a batch runs exactly as a one-member batch
with seed ``seeds[b]``. Every error is one line that starts with the option as typed
(``--env gym:Pendulum-v1: ...``, ``--abstract-states 20: ...``).
"""

from __future__ import annotations

import contextlib
import importlib
import math
import os
import re
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from tactile_rl.abstractors import (
    Abstractor,
    AutoencoderAbstractor,
    EqualDivision,
    GridAbstractor,
    KMeansAbstractor,
    PerAgentAbstractor,
)
from tactile_rl.abstractors.grid import grid_cells, smallest_grid
from tactile_rl.agent.torchrl_world import TorchRLWorld
from tactile_rl.envs.gym.config import (
    CONTINUOUS_ABSTRACTORS,
    DEFAULT_ABSTRACT_STATES,
    DISCRETE_ABSTRACTORS,
    GymConfig,
)

STATE_ABSTRACTION_SEED_SHIFT = 1_000_003
"""Added to an agent's abstractor seed for its state abstraction (another stream than its
inSkills' abstractor)."""


@dataclass
class GymParts:
    """What :func:`build_gym` makes, for ``CuriousAgent(n_states, n_primitives, config,
    abstractor, seeds=..., sensor_key=sensor_key, learn_key=learn_key)`` and the run.

    Attributes:
        world: the B members (``world.batch_size == len(seeds)``).
        abstractor: the inSkills' abstractor with k clusters: batch shape ``()`` for one
            seed, ``[B]`` for more; None when k = 0.
        sensor_key: the observation the inSkills' abstractor classifies at every step.
        learn_key: the observation it learns from.
        n_states: |S|, the env's states (discrete) or N abstract states (continuous).
        n_primitives: the env's actions.
        continuous: whether the observation is a Box (states from a state abstraction).
        abstractor_kind: the ``--abstractor`` in use (the env's default resolved).
        state_abstraction: the world's state abstraction (continuous), else None.
        observation_space: the gymnasium space of the state observation (its bounds, e.g.
            for a picture of the observation plane).
    """

    world: TorchRLWorld
    abstractor: Abstractor | None
    sensor_key: str
    learn_key: str
    n_states: int
    n_primitives: int
    continuous: bool
    abstractor_kind: str
    state_abstraction: Abstractor | None
    observation_space: Any

    def describe(self, env_id: str) -> str:
        """One line for a run's start or summary: what the states are and what the inSkills
        cluster."""
        k = 0 if self.abstractor is None else self.abstractor.num_clusters
        if not self.continuous:
            return (f"{env_id}: discrete observation, {self.n_states} states; {k} inSkills over "
                    f"equal divisions of the state index")
        dims = math.prod(self.observation_space.shape)
        inskills = "autoencoder" if self.abstractor_kind == "autoencoder" else "k-means"
        return (f"{env_id}: continuous observation ({dims} values), {self.n_states} abstract "
                f"states by {self.abstractor_kind}; {k} inSkills over {inskills} clusters")


@contextlib.contextmanager
def _current_folder_importable() -> Iterator[None]:
    """The current folder on ``sys.path`` for a while (as ``python -m`` would have it)."""
    folder = os.getcwd()
    added = folder not in sys.path
    if added:
        sys.path.insert(0, folder)
    try:
        yield
    finally:
        if added:
            with contextlib.suppress(ValueError):
                sys.path.remove(folder)


def make_env(config: GymConfig) -> Any:
    """One ``gymnasium.make(config.id, **config.options)``.

    ``MODULE:ID`` imports MODULE first, finding it in the current folder as well as on the
    path (no ``PYTHONPATH=.`` needed); importing it registers ID.

    Raises:
        ValueError: gymnasium is missing, the module or the id is unknown, or the env refuses
            an option (one line, naming the option as typed).
    """
    try:
        import gymnasium
    except ImportError:
        raise ValueError(f"{config.label} needs gymnasium: pip install 'tactile-rl[gym]'"
                         ) from None
    module, colon, _ = config.id.rpartition(":")
    if colon:
        try:
            with _current_folder_importable():
                importlib.import_module(module)
        except ImportError as error:
            raise ValueError(f"{config.label}: cannot import the module {module!r} (looked in "
                             f"the current folder {os.getcwd()} and on the path): {error}"
                             ) from None
    try:
        return gymnasium.make(config.id, **config.options)
    except TypeError as error:  # the constructor's own complaint about a keyword
        named = re.search(r"keyword argument '(\w+)'", str(error))
        if named and named.group(1) in config.options:
            key = named.group(1)
            raise ValueError(f"--env-option {key}={config.options[key]!r}: {config.id} takes no "
                             f"option {key!r} ({error})") from None
        raise ValueError(f"{config.label}: the env refused its options "
                         f"{config.options}: {error}") from None
    except gymnasium.error.Error as error:
        raise ValueError(f"{config.label}: gymnasium cannot make it: {error}") from None
    except Exception as error:  # an env's own checks of its options (e.g. a bad map_name)
        raise ValueError(f"{config.label}: gymnasium could not make it with options "
                         f"{config.options}: {type(error).__name__}: {error}") from None


def _per_agent(members: list[Abstractor]) -> Abstractor:
    """One agent's abstractor as it is, B agents' side by side."""
    return members[0] if len(members) == 1 else PerAgentAbstractor(members)


def build_gym(config: GymConfig, abstractor: str, k: int, seeds: Sequence[int],
              abstractor_seed_offset: int) -> GymParts:
    """The world of ``len(seeds)`` members of the env and the inSkills' abstractor (the rules
    are the module docstring's).

    Args:
        config: the env and its state abstraction.
        abstractor: ``--abstractor`` as given (``""``: the env's default, ``equal-division``
            for a discrete observation, ``kmeans`` for a continuous one).
        k: the inSkills (0: no inSkills' abstractor).
        seeds: one per agent (B = ``len(seeds)``): member b's env seed.
        abstractor_seed_offset: agent b's abstractors are seeded ``seeds[b] +`` this (its
            state abstraction also ``+ STATE_ABSTRACTION_SEED_SHIFT``).

    Raises:
        ValueError: one line naming the option and value at fault.
    """
    from tactile_rl.envs.gym.lockstep_env import GymnasiumBatch

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("--seeds: at least one seed (one agent)")
    if k < 0:
        raise ValueError(f"--inskills must be >= 0, got {k}")
    members = [make_env(config) for _ in seeds]
    try:
        env = GymnasiumBatch(members, seeds)
    except ValueError as error:
        raise ValueError(f"{config.label}: {error}") from None
    key = config.observation_key
    if key not in env.spaces:
        raise ValueError(f"--observation-key {key}: {config.id} has no observation {key!r}; its "
                         f"observations: {', '.join(env.spaces)}")
    space: Any = env.spaces[key]  # a gymnasium Discrete or Box
    abstractor_seeds = [s + abstractor_seed_offset for s in seeds]
    if env.discrete[key]:
        if config.abstract_states is not None:
            raise ValueError(f"--abstract-states {config.abstract_states}: {config.id}'s "
                             f"observation is discrete ({space.n} states), its states are "
                             f"its own")
        if abstractor not in ("", *DISCRETE_ABSTRACTORS):
            raise ValueError(f"--abstractor {abstractor}: {config.id}'s observation is "
                             f"discrete ({space.n} states); its inSkills divide the state "
                             f"index ({', '.join(DISCRETE_ABSTRACTORS)})")
        world = TorchRLWorld(env, state_key=key, step_keys=())
        inskills: Abstractor | None = (None if k == 0 else EqualDivision(k) if len(seeds) == 1
                    else EqualDivision(k, batch_shape=[len(seeds)]))
        return GymParts(world=world, abstractor=inskills, sensor_key="state",
                        learn_key="state", n_states=world.n_states,
                        n_primitives=world.n_primitives, continuous=False,
                        abstractor_kind=DISCRETE_ABSTRACTORS[0], state_abstraction=None,
                        observation_space=space)
    kind = abstractor or CONTINUOUS_ABSTRACTORS[0]
    dims = math.prod(space.shape)
    if kind not in CONTINUOUS_ABSTRACTORS:
        raise ValueError(f"--abstractor {kind}: {config.id}'s observation {key!r} is "
                         f"continuous (a Box of {dims} values); take "
                         f"{', '.join(CONTINUOUS_ABSTRACTORS)}")
    if key == "state":
        raise ValueError("--observation-key state: the world's own key for the states; a "
                         "continuous observation needs another name")
    n = config.abstract_states
    if kind == "grid":
        n = smallest_grid(dims, DEFAULT_ABSTRACT_STATES) if n is None else n
        try:
            grid_cells(n, dims)
        except ValueError as error:
            raise ValueError(f"--abstract-states {n}: {error}") from None
    elif n is None:
        n = DEFAULT_ABSTRACT_STATES
    low, high = space.low.reshape(-1), space.high.reshape(-1)

    def state_member(seed: int) -> Abstractor:
        if kind == "grid":
            return GridAbstractor(n, low=low, high=high)
        if kind == "autoencoder":
            return AutoencoderAbstractor(n, dims, seed=seed)
        return KMeansAbstractor(n, dims, seed=seed, standardize=True)

    def inskill_member(seed: int) -> Abstractor:
        if kind == "autoencoder":
            return AutoencoderAbstractor(k, dims, seed=seed)
        return KMeansAbstractor(k, dims, seed=seed, standardize=True)

    state_members = [state_member(s + STATE_ABSTRACTION_SEED_SHIFT) for s in abstractor_seeds]
    kept = getattr(getattr(state_members[0], "buffer", None), "capacity", n)
    if n > kept:  # k-means on a buffer of fewer observations than clusters never trains
        raise ValueError(f"--abstract-states {n}: {kind} clusters the last {kept} observations, "
                         f"so at most {kept} states")
    state_abstraction = PerAgentAbstractor(state_members)
    world = TorchRLWorld(env, state_key=key, step_keys=(), state_abstraction=state_abstraction)
    clusters = None if k == 0 else _per_agent([inskill_member(s) for s in abstractor_seeds])
    return GymParts(world=world, abstractor=clusters, sensor_key=key, learn_key=key,
                    n_states=n, n_primitives=world.n_primitives, continuous=True,
                    abstractor_kind=kind, state_abstraction=state_abstraction,
                    observation_space=space)
