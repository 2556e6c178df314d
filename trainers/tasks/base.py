"""The interface every task of ``tactile-rl exploit`` implements."""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tactile_rl.agent import AgentConfig, CuriousAgent, EpisodeResult, World
from tactile_rl.trainers.exploit_config import agent_with_options
from tactile_rl.trainers.run_config import RunConfig

if TYPE_CHECKING:
    from tactile_rl.trainers.exploit_config import ExploitConfig
    from tactile_rl.trainers.run_loop import Run

COMMON_FIELDS = ("episode", "external_reward", "goals")
"""Every task's first metrics columns: the episode's external reward, and its goals (steps
that reached the exSkill's goal)."""


class Task(ABC):
    """One task: where it runs, how its agent is built, what it measures."""

    name: str
    env: str | None
    """The env it runs on (a skill set must have been learned there); None: any env (the
    skill set's, or ``--env``)."""
    episodes: int
    """Its default length in episodes."""
    share_external_reward: bool = False
    """Its default for ``--share-external-reward``."""
    fields: tuple[str, ...] = ()
    """Its metrics columns after :data:`COMMON_FIELDS`."""

    @abstractmethod
    def build(self, config: ExploitConfig, skills: dict[str, Any] | None,
              cache_dir: Path | None) -> tuple[CuriousAgent, World]:
        """The task agent (the skill set's learned state loaded, if given) and its world."""

    def row(self, run: Run, result: EpisodeResult, b: int = 0) -> dict[str, Any]:
        """Agent ``b``'s metrics of one episode, after ``episode`` (a task runs one agent)."""
        record = result.record.agent(b)
        return {"external_reward": record.external_reward, "goals": record.goals,
                **self.extra_row(run, result)}

    def extra_row(self, run: Run, result: EpisodeResult) -> dict[str, Any]:
        """The task's own columns (:attr:`fields`)."""
        return {}

    def read_row(self, row: dict[str, str]) -> dict[str, Any]:
        """A row read back from ``metrics.csv`` with the types :meth:`row` gives."""
        typed: dict[str, Any] = dict(row)
        typed["episode"], typed["goals"] = int(row["episode"]), int(row["goals"])
        typed["external_reward"] = float(row["external_reward"])
        typed["states_covered"] = int(row["states_covered"])
        return typed

    def setup_line(self, config: ExploitConfig, cache_dir: Path | None) -> str | None:
        """Printed before a long set-up (None: nothing)."""
        return None

    @abstractmethod
    def summary(self, rows: list[dict[str, Any]], config: ExploitConfig) -> str:
        """The one-line result after the run (without the run folder)."""

    def saved_run(self, skills: dict[str, Any]) -> RunConfig:
        """The skill set's exploration configuration, checked against the task's env."""
        saved = RunConfig.from_dict(skills["config"])
        if self.env is not None and saved.env != self.env:
            raise ValueError(f"the skill set was learned on {saved.env!r}, the task {self.name} "
                             f"needs {self.env}")
        return saved


def task_agent_config(config: ExploitConfig, base: AgentConfig, share: bool) -> AgentConfig:
    """The task agent's configuration: the skill set's (or a fresh one) with ``exploit``'s
    agent options and the task's execution choices."""
    if config.share_external_reward is not None:
        share = config.share_external_reward
    return dataclasses.replace(agent_with_options(base, config.agent_options),
                               ex_skill_actions=config.ex_skill_actions,
                               ex_skill_epsilon=config.ex_skill_epsilon,
                               epsilon_actions=config.epsilon_actions,  # type: ignore[arg-type]
                               share_external_reward=share)
