"""Placeholder of the gym section (replaced by the gym adapter's own module)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class GymConfig:
    id: str = ""
    options: dict[str, Any] = dataclasses.field(default_factory=dict)
    abstract_states: int | None = None
    observation_key: str = "observation"


def parse_env_option(text: str) -> tuple[str, Any]:
    key, _, value = text.partition("=")
    return key, value
