"""Where tactile-rl keeps things, wherever the command runs.

- **Runs** (``explore``, ``exploit``, the figures' runs): ``./runs`` under the folder the
  command runs in, or ``--run-dir``.
- **Caches** (the finger's scripted recordings, made once and reused): the user's cache
  folder, ``$XDG_CACHE_HOME/tactile-rl`` (default ``~/.cache/tactile-rl``);
  ``$TACTILE_RL_CACHE`` overrides it.
- **Released skill sets**: ``checkpoints/pretrained/`` of the checkout the package is
  installed from, found relative to the package, so ``--skills`` may name one from any
  folder (``finger-paper``, ``finger-paper.pt`` or ``checkpoints/pretrained/finger-paper.pt``).
"""

from __future__ import annotations

import os
from pathlib import Path

RUNS_ROOT = Path("runs")
"""Where runs go without ``--run-dir`` (relative: under the current folder)."""
_PACKAGE_ROOT = Path(__file__).resolve().parents[1]
RELEASED_SKILLS = (_PACKAGE_ROOT / "checkpoints" / "pretrained"
                   if (_PACKAGE_ROOT / "checkpoints" / "pretrained").is_dir()
                   else _PACKAGE_ROOT / "pretrained")
"""The released skill sets (``tactile-rl reproduce pretrained``): ``checkpoints/pretrained/``
of the checkout for an editable install, ``tactile_rl/pretrained/`` inside a wheel's."""
RELEASED_SKILLS_IN_CHECKOUT = Path("checkpoints/pretrained")
"""How the README names that folder (relative to the checkout)."""


def cache_dir() -> Path:
    """The user's cache folder for tactile-rl (see the module doc)."""
    override = os.environ.get("TACTILE_RL_CACHE")
    if override:
        return Path(override).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "tactile-rl"


def recordings_cache() -> Path:
    """Where the finger's scripted recordings are cached."""
    return cache_dir() / "finger-recordings"


def released_skill_set(name: str) -> Path:
    """The released skill set ``name`` (``finger-paper`` or ``finger-paper.pt``)."""
    return RELEASED_SKILLS / (name if name.endswith(".pt") else f"{name}.pt")


def resolve_skills(path: Path | str) -> Path:
    """``--skills PATH``: the file as given if it exists; a run folder's ``last.pt`` for a
    folder; else, for a bare name or a path in the checkout's ``checkpoints/pretrained``, the
    released skill set of that name."""
    path = Path(path)
    if path.is_dir():
        return path / "last.pt"
    if path.exists():
        return path
    if path.parent in (Path("."), RELEASED_SKILLS_IN_CHECKOUT):
        released = released_skill_set(path.name)
        if released.is_file():
            return released
    return path
