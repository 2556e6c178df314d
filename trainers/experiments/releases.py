"""The released skill sets: each one's file name and the ``tactile-rl explore`` options that
make it (standard library only, for ``tactile-rl reproduce pretrained --only``'s choices);
:mod:`tactile_rl.trainers.experiments.pretrained` makes and checks them.
"""

from __future__ import annotations

from dataclasses import dataclass

from tactile_rl.envs.finger.surface_names import SURFACE_NAMES
from tactile_rl.trainers.locations import RELEASED_SKILLS

RELEASE_DIR = RELEASED_SKILLS
SEED = 0
FINGER_EPISODES, CHAIN_WALK_EPISODES = 100, 200
CHAIN_WALK_K = (4, 7, 10)


@dataclass(frozen=True)
class Release:
    """One released skill set: its file name and the ``tactile-rl explore`` options."""

    name: str
    options: tuple[str, ...]

    @property
    def command(self) -> str:
        return "tactile-rl explore " + " ".join(self.options)


def releases() -> dict[str, Release]:
    """Every released skill set by name, fingers first."""
    made = [Release(f"finger-{surface.replace('_', '-')}",
                    ("--env", "finger-sim", "--surface", surface.replace("_", "-"),
                     "--inskills", "5", "--episodes", str(FINGER_EPISODES),
                     "--seed", str(SEED)))
            for surface in SURFACE_NAMES]
    made += [Release(f"chain-walk-k{k}",
                     ("--env", "chain-walk", "--inskills", str(k),
                      "--episodes", str(CHAIN_WALK_EPISODES), "--seed", str(SEED)))
             for k in CHAIN_WALK_K]
    return {release.name: release for release in made}
