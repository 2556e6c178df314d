"""Frozen configuration dataclasses with the paper's symbols and Table 1 defaults.

Every field keeps the paper's name (``w_p``, ``tau_z``, ``r_x``...) so that code and paper can
be read side by side. Each dataclass validates itself on construction and raises a
``ValueError`` that names the offending field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

ProgressForm = Literal["max", "sum", "mean", "per-state"]
PROGRESS_FORMS: tuple[str, ...] = ("max", "sum", "mean", "per-state")


def check_unit_interval(name: str, value: float, *, open_low: bool = False) -> None:
    """Raise ``ValueError`` unless ``value`` lies in [0, 1] (or (0, 1] with ``open_low``)."""
    low_ok = value > 0.0 if open_low else value >= 0.0
    if not (low_ok and value <= 1.0):
        interval = "(0, 1]" if open_low else "[0, 1]"
        raise ValueError(f"{name} must be in {interval}, got {value!r}")


def check_positive(name: str, value: float) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number > 0 (a length, a rate)."""
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a positive number, got {value!r}")


def check_at_least(name: str, value: int, minimum: int) -> None:
    """Raise ``ValueError`` unless ``value`` is an integer >= ``minimum`` (a count)."""
    if int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    """Raise ``ValueError`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}; got {value!r}")


@dataclass(frozen=True)
class ModelConfig:
    """Update weights of the augmented Markov model (paper section 2.1.2, Table 1).

    Defaults are the chain-walk column of Table 1; :meth:`finger` gives the tactile platform's.
    """

    w_d: float = 0.2
    """Duration update weight (Eq. 1 applied to d)."""
    w_q: float = 0.2
    """Long-term reward update weight (Eq. 1 applied to q once per episode)."""
    w_r: float = 0.2
    """Short-term reward update weight (Eq. 1 applied to r_j)."""
    w_z: float = 0.2
    """Termination probability update weight (Eq. 1 applied to z_j)."""
    w_p: float = 0.33
    """Transition probability increment: p <- (p + w_p e_s') / (1 + w_p)."""
    w_o: float = 0.01
    """Pruning threshold: entries with p(s'|s,a) < w_o leave the model."""
    w_f: float = 0.1
    """Failure penalty added to r_j(s, a, .) when module j ends by reaching tau_z."""
    progress: ProgressForm = "max"
    """Form of an inSkill's progress (docs/design.md#progress): ``max`` over (s, a) of sum_s' |p dq|
    (default), ``sum`` over all (s, a, s') as Eq. 10 is printed, ``mean`` over supported
    (s, a), or ``per-state``: r_j(s) = sum over a, s' of |p dq|, the progressor's reward for
    calling inSkill j in state s, with max_s r_j(s) as the inSkill's intrinsic reward (stable
    when below r_x)."""

    def __post_init__(self) -> None:
        for name in ("w_d", "w_q", "w_r", "w_z", "w_p"):
            check_unit_interval(name, getattr(self, name), open_low=True)
        check_unit_interval("w_o", self.w_o)
        if self.w_f < 0.0:
            raise ValueError(f"w_f must be >= 0, got {self.w_f!r}")
        check_choice("progress", self.progress, PROGRESS_FORMS)

    @classmethod
    def finger(cls, **overrides: Any) -> ModelConfig:
        """Table 1's tactile-platform column (the same weights with ``w_f = 0``)."""
        return cls(**{"w_f": 0.0, **overrides})


ConfigT = TypeVar("ConfigT")


def config_from_dict(cls: type[ConfigT], values: dict[str, Any]) -> ConfigT:
    """Build a config dataclass from a plain dict, rejecting unknown keys by name."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} field(s): {', '.join(unknown)}")
    return cls(**values)
