"""The names of the paper's five surfaces, in the standard library alone (the command line
checks a ``--surface`` without importing the simulation; :mod:`tactile_rl.envs.finger.surfaces`
holds the surfaces themselves, under these names)."""

from __future__ import annotations

SURFACE_NAMES = ("grating320", "grating480", "paper", "fine_textile", "coarse_textile")
"""The simulation's names of the surfaces, in the paper's order."""
SURFACE_ALIASES: dict[str, str] = {name.replace("_", "-"): name for name in SURFACE_NAMES}
"""The issue's hyphenated surface names (``coarse-textile``) -> the simulation's names."""


def surface_name(name: str) -> str:
    """The simulation's name of a surface given either way (``coarse-textile`` or
    ``coarse_textile``); a clear error lists the known names otherwise."""
    resolved = SURFACE_ALIASES.get(name, name)
    if resolved not in SURFACE_NAMES:
        raise ValueError(f"surface must be one of {', '.join(SURFACE_ALIASES)} (or with "
                         f"underscores); got {name!r}")
    return resolved
