"""A run folder's summary figures, read from what its ``config.json`` and ``metrics.csv`` record.

One row of a sweep's table (:mod:`tactile_rl.trainers.sweep`); the same measures the figures report:

- every run: ``states_covered``, the distinct states visited by the run's end, and
  ``full_coverage_episode``, the first episode by which every state had been visited, where
  the state count is known (:func:`state_count`);
- an exploration run (``tactile-rl explore``): ``coverage_episode``, the first episode whose
  walk had reached the chain's last state (the chain walk only); ``takeover_episode``, from
  which the explorer holds the majority of the progressor's steps to the end
  (:func:`tactile_rl.trainers.stabilisation.explorer_takeover_from`, the reported stabilisation
  episode); ``rewards_below_r_x_from``, the paper's reward criterion; ``furthest_state``, the
  furthest state reached in the run;
- an exploitation run (``tactile-rl exploit``): ``task_success``, the share of episodes in
  which the goal was reached; ``reward_per_episode``, the mean external reward;
  ``first_goal_episode``, the first episode that reached it.

``episodes_run`` is the number of episodes in ``metrics.csv``. Every figure is None where the
run never got there (or the run is of the other kind).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tactile_rl.trainers.run import CONFIG_FILE, METRICS_FILE, read_metrics
from tactile_rl.trainers.stabilisation import (
    explorer_takeover_from,
    has_explorer_steps,
    rewards_below_r_x_from,
)

EXPLORATION_FIGURES = ("states_covered", "full_coverage_episode", "coverage_episode",
                       "takeover_episode", "rewards_below_r_x_from", "furthest_state")
TASK_FIGURES = ("task_success", "reward_per_episode", "first_goal_episode")
FIGURES = ("episodes_run", *EXPLORATION_FIGURES, *TASK_FIGURES)
"""The columns of a run's summary, in the table's order."""


def coverage_episode(rows: list[dict[str, str]], n_states: int) -> int | None:
    """The first episode whose walk had reached the chain's last state (None if none did)."""
    return next((int(r["episode"]) for r in rows if int(r["furthest_so_far"]) == n_states - 1),
                None)


def state_count(config: dict[str, Any], run_dir: Path | None = None) -> int | None:
    """How many states a run's env has: from its ``config.json`` values where they say it
    (the chain walk's ``n_states``, a continuous gym env's abstract states), else from the
    run's ``last.pt`` (the states its coverage is counted over); None if neither says."""
    if "chain_walk" in config and config.get("env") == "chain-walk":
        return int(config["chain_walk"]["n_states"])
    gym = config.get("gym")
    if isinstance(gym, dict) and gym.get("abstract_states"):
        return int(gym["abstract_states"])
    if run_dir is not None and (run_dir / "last.pt").is_file():
        from tactile_rl.trainers.checkpoint import load_checkpoint

        try:
            covered = load_checkpoint(run_dir / "last.pt").get("covered")
        except ValueError:  # not a checkpoint (named when the run is resumed)
            return None
        return None if covered is None else int(covered.shape[-1])
    return None


def full_coverage_episode(rows: list[dict[str, Any]], n_states: int | None) -> int | None:
    """The first episode by which every one of ``n_states`` states had been visited."""
    if n_states is None:
        return None
    return next((int(r["episode"]) for r in rows if int(r["states_covered"]) >= n_states),
                None)


def coverage_line(config: dict[str, Any], rows: list[dict[str, Any]],
                  n_states: int | None = None) -> str:
    """The run summary's words on coverage: the states covered of how many, and when all
    were (the chain walk also says when its last state was first reached)."""
    n_states = n_states or state_count(config)
    covered = int(rows[-1]["states_covered"]) if rows else 0
    line = f"{covered} of {n_states} states visited" if n_states else f"{covered} states visited"
    full = full_coverage_episode(rows, n_states)
    if n_states:
        line += f" (all by episode {full})" if full is not None else ""
    if config.get("env") == "chain-walk":
        reached = coverage_episode(rows, int(config["chain_walk"]["n_states"]))
        line += ("; the whole chain was first reached in episode " + str(reached)
                 if reached is not None else "; the whole chain was not reached")
    return line


def exploration_figures(config: dict[str, Any], rows: list[dict[str, str]]) -> dict[str, Any]:
    """The summary of an exploration run (its ``config.json`` values and metrics rows)."""
    agent = config["agent"]
    on_chain = config["env"] == "chain-walk"
    return {
        "coverage_episode": (coverage_episode(rows, config["chain_walk"]["n_states"])
                             if on_chain else None),
        "takeover_episode": (explorer_takeover_from(rows, agent["tau_e"])
                             if rows and has_explorer_steps(rows) else None),
        "rewards_below_r_x_from": rewards_below_r_x_from(rows, agent["k"], agent["r_x"]),
        "furthest_state": (max((int(r["furthest_so_far"]) for r in rows), default=None)
                           if on_chain else None),
    }


def task_figures(rows: list[dict[str, str]]) -> dict[str, Any]:
    """The summary of an exploitation run's metrics rows."""
    if not rows:
        return dict.fromkeys(TASK_FIGURES)
    reached = [int(r["episode"]) for r in rows if int(r["goals"]) > 0]
    return {"task_success": len(reached) / len(rows),
            "reward_per_episode": sum(float(r["external_reward"]) for r in rows) / len(rows),
            "first_goal_episode": reached[0] if reached else None}


def summary_figures(run_dir: Path) -> dict[str, Any]:
    """Every summary figure of the run in ``run_dir`` (all None for a folder without a run)."""
    figures: dict[str, Any] = dict.fromkeys(FIGURES)
    config_path = run_dir / CONFIG_FILE
    if not config_path.is_file():
        return figures
    config = json.loads(config_path.read_text())
    rows = read_metrics(run_dir / METRICS_FILE)
    figures["episodes_run"] = len(rows)
    if rows and "states_covered" in rows[0]:
        figures["states_covered"] = int(rows[-1]["states_covered"])
        figures["full_coverage_episode"] = full_coverage_episode(rows,
                                                                 state_count(config, run_dir))
    if "task" in config:  # an exploitation run (ExploitConfig)
        figures.update(task_figures(rows))
    else:
        figures.update(exploration_figures(config, rows))
    return figures
