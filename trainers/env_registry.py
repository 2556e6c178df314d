"""The envs a run can use, keyed by ``--env``: one entry each (standard library only).

An entry owns what is particular to its env: the sections of the run's configuration that
apply to it (``config.json`` holds only those), the abstractors it can use, Table 1's column
its agent defaults to, its budgets, and its factory (``module:function``, imported only when a
run is built, so that ``--help`` and argument errors never load torch). Adding an env is one
entry here and its factory (:mod:`tactile_rl.trainers.run_factory` holds the project's own).
"""

from __future__ import annotations

from dataclasses import dataclass

GYM_PREFIX = "gym:"
"""``--env gym:<ID>`` (or ``gym:<module>:<ID>``, gymnasium's form for a user's own env)."""


@dataclass(frozen=True)
class EnvEntry:
    """One ``--env`` value and what goes with it."""

    name: str
    summary: str
    """What the env is, for ``--help``."""
    sections: tuple[str, ...]
    """The fields of :class:`tactile_rl.trainers.run_config.RunConfig` that configure it."""
    abstractors: tuple[str, ...]
    """The abstractors it can use; the first is its default ("" lets the env choose)."""
    factory: str
    """``module:function`` that builds the run's agent and world."""
    finger_column: bool = False
    """Whether the agent defaults to Table 1's tactile-platform column (else the chain walk's)."""
    episodes: int = 200
    checkpoint_every: int = 50
    finger: bool = False
    """Whether runs on it report the finger's skills (cluster counts, movement names)."""


FACTORIES = "tactile_rl.trainers.run_factory"
ENTRIES: dict[str, EnvEntry] = {entry.name: entry for entry in (
    EnvEntry("chain-walk", "the noisy chain walk (section 3.1)", ("chain_walk",),
             ("equal-division",), f"{FACTORIES}:chain_walk"),
    EnvEntry("finger-sim", "the simulated finger (section 3.2.2)", ("finger",),
             ("kmeans", "autoencoder"), f"{FACTORIES}:finger_sim", finger_column=True,
             episodes=100, checkpoint_every=25, finger=True),
    EnvEntry("finger-hw", "the real finger or its emulator", ("finger", "hardware"),
             ("kmeans", "autoencoder"), f"{FACTORIES}:finger_hw", finger_column=True,
             episodes=100, checkpoint_every=25, finger=True),
    EnvEntry("gym", "a gymnasium env through TorchRL's GymEnv", ("gym",),
             ("", "equal-division", "kmeans", "autoencoder", "grid"), f"{FACTORIES}:gym"),
)}
ENVS = ("chain-walk", "finger-sim", "finger-hw")
"""The ``--env`` values besides ``gym:<ID>``."""
SECTIONS = ("chain_walk", "finger", "hardware", "gym")
"""Every env section a run configuration has."""


def entry_of(env: str, option: str = "--env") -> EnvEntry:
    """The entry of an ``--env`` value.

    Raises:
        ValueError: an unknown value (the message lists the known ones).
    """
    if env.startswith(GYM_PREFIX):
        if len(env) == len(GYM_PREFIX):
            raise ValueError(f"{option} gym: needs an env id, e.g. gym:FrozenLake-v1")
        return ENTRIES["gym"]
    if env in ENTRIES and env != "gym":
        return ENTRIES[env]
    raise ValueError(f"{option} must be one of {', '.join(ENVS)} or gym:<ID> (a gymnasium "
                     f"env, e.g. gym:FrozenLake-v1 or gym:their_module:TheirEnv-v0); got "
                     f"{env!r}")


def all_abstractors() -> list[str]:
    """Every abstractor some env can use (the ``--abstractor`` choices)."""
    return sorted({kind for entry in ENTRIES.values() for kind in entry.abstractors if kind})
