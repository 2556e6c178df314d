"""How far a regenerated skill set agrees with the released one: three levels.

``tactile-rl reproduce pretrained --check`` judges each regenerated set (:func:`judge`):

- ``bit-exact``: ``torch.save``'s records are the same bytes;
- ``behaviourally equal``: the bits differ (float rounding differs across CPUs,
  docs/pretrained.md#across-machines) but what the run learned is the same:

  - finger: the same configuration; the inSkills matched one to one by their cluster means
    (the assignment of least total distance: a run that forked may number the same clusters
    differently); the same skill found by every matched inSkill (the nearest scripted
    movement, free, tap or slide, of its cluster mean, recomputed from each file's means);
    every matched inSkill's greedy value (its max Q, averaged over the states the runs
    visited) within ``VALUE_TOLERANCE`` of the released one's; the explorer's takeover
    episode within ``TAKEOVER_TOLERANCE`` episodes; and the classification task's mean
    reward over a fixed evaluation (``EVALUATION``: the task on the set's own surface, seed
    0, 30 episodes, run with each set on this machine) within the 95% confidence interval of
    the difference of the two means;
  - the chain walk has no such level: its runs pass none of the CPU-dependent stages of the
    finger (MEMS synthesis, filters, FFT), so its sets must regenerate bit-exactly anywhere;

- ``different``: anything else, with what differs.

The figures each verdict rests on are in :attr:`Verdict.figures`, which ``--check`` prints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from scipy.optimize import linear_sum_assignment

from tactile_rl.envs.finger.scripted import record_scripted
from tactile_rl.envs.finger_observer import nearest_movements
from tactile_rl.envs.finger_world import observer
from tactile_rl.markov_model import AugmentedMarkovModel
from tactile_rl.trainers.checkpoint import load_checkpoint, records
from tactile_rl.trainers.experiments.fig12 import mean, sem
from tactile_rl.trainers.exploitation import ExploitConfig, exploit
from tactile_rl.trainers.locations import recordings_cache
from tactile_rl.trainers.run_config import RunConfig

BIT_EXACT, EQUAL, DIFFERENT = "bit-exact", "behaviourally equal", "different"
TAKEOVER_TOLERANCE = 10
"""Episodes the explorer's takeover may move: about one standard deviation of the takeover
across seeds (9.2 episodes over 15 finger runs, 3 seeds x 5 surfaces:
docs/finger-curiosity.md#when-the-inskills-stabilise). A run that rounding forked is taken to
differ at most as a run of another seed does; a move beyond what a change of seed typically
gives is not rounding."""
VALUE_TOLERANCE = 0.2
"""Relative difference allowed between two matched inSkills' greedy values. Measured on this
machine's forked regenerations (docs/pretrained.md#across-machines): at most 8.7% (grating480)
and 5.6% (fine textile); an inSkill whose Q is zeroed is 100% off."""
EVALUATION = ExploitConfig(task="classify-surface", episodes=30, seed=0)
"""The fixed evaluation of a finger set: the classification task on its own surface."""
Z_95 = 1.959964
"""The normal quantile of a two-sided 95% interval."""


@dataclass
class Verdict:
    """One skill set's level, what differs and the figures it rests on."""

    level: str
    differences: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)

    def line(self) -> str:
        text = self.level
        if self.figures:
            text += " (" + "; ".join(self.figures) + ")"
        if self.differences:
            text += ": " + "; ".join(self.differences)
        return text


def evaluation_rewards(skills: dict[str, Any], episodes: int = EVALUATION.episodes) -> list[float]:
    """The classification task's external reward per episode with ``skills`` (the fixed
    evaluation, on the set's own surface)."""
    config = ExploitConfig(task=EVALUATION.task, episodes=episodes, seed=EVALUATION.seed)
    rows = exploit(config, skills=skills, cache_dir=recordings_cache())
    return [float(row["external_reward"]) for row in rows]


def skills_of_means(config: dict[str, Any], means_by_file: list[torch.Tensor]) -> list[list[str]]:
    """Each inSkill's nearest scripted movement (free, tap, slide) for each file's k-means
    means ``[k, D]``, against the references of the run's own calibration recording."""
    finger = RunConfig.from_dict(config).finger
    recording = record_scripted(finger.surface, finger.calibration_repetitions,
                                seed=finger.calibration_seed, cache_dir=recordings_cache())
    references = observer(finger, recording).movement_references
    return [nearest_movements(means, references)[0] for means in means_by_file]


def matched_inskills(means: torch.Tensor, tracked_means: torch.Tensor) -> list[int]:
    """For each inSkill of the regenerated set, the released inSkill it is matched with: the
    one-to-one assignment of cluster means of least total Euclidean distance."""
    distances = torch.cdist(means.to(torch.float64), tracked_means.to(torch.float64))
    _, columns = linear_sum_assignment(distances.numpy())  # rows come in order 0..k-1
    return [int(c) for c in columns]


def greedy_values(agent: dict[str, Any], visited: torch.Tensor, k: int) -> list[float]:
    """Per inSkill, its greedy value max_a Q averaged over the ``visited`` states ``[S]``."""
    best = agent["q"][0, :k].max(-1).values  # [k, S]
    return [float(best[j][visited].mean()) for j in range(k)]


def rewards_agree(made: list[float], tracked: list[float]) -> tuple[bool, str]:
    """Whether two evaluations' mean rewards agree within the 95% CI of their difference
    (Welch's standard error); and the figures."""
    m1, m2 = mean(made), mean(tracked)
    half = Z_95 * math.hypot(sem(made), sem(tracked))
    agree = abs(m1 - m2) <= half
    return agree, (f"task reward {m1:.2f} vs {m2:.2f} per episode over {len(made)} episodes, "
                   f"difference {m1 - m2:+.2f}, 95% CI +-{half:.2f}")


def _tensor_differences(a: dict[str, Any], b: dict[str, Any], keys: tuple[str, ...]) -> str:
    parts = []
    for key in keys:
        x, y = a[key], b[key]
        if x.shape != y.shape:
            parts.append(f"{key} shapes {list(x.shape)} != {list(y.shape)}")
        else:
            parts.append(f"{key}: {int((x != y).sum())} of {x.numel()} entries differ")
    return ", ".join(parts)


def judge(made: Path, tracked: Path, evaluate: bool = True,
          episodes: int = EVALUATION.episodes) -> Verdict:
    """The level at which the regenerated ``made`` agrees with the released ``tracked``.

    Args:
        evaluate: run the classification task's evaluation for a finger set whose bits
            differ (without it the reward criterion is not checked, and says so).
        episodes: the evaluation's episodes with each set (the check's are
            ``EVALUATION.episodes``; fewer only make the interval wider).
    """
    if not tracked.is_file():
        return Verdict(DIFFERENT, ["the tracked file is missing"])
    if records(made) == records(tracked):
        return Verdict(BIT_EXACT)
    a, b = load_checkpoint(made), load_checkpoint(tracked)
    if a.get("config") != b.get("config"):
        return Verdict(DIFFERENT, ["the runs' configurations differ"])
    agent_a, agent_b = a["agent"], b["agent"]
    verdict = Verdict(EQUAL)
    counts_a = AugmentedMarkovModel.saved(agent_a).counts
    counts_b = AugmentedMarkovModel.saved(agent_b).counts
    verdict.figures.append(_tensor_differences({"model.counts": counts_a, "q": agent_a["q"]},
                                               {"model.counts": counts_b, "q": agent_b["q"]},
                                               ("model.counts", "q")))
    summary_a, summary_b = a["skill_set"], b["skill_set"]
    if a["config"]["env"] != "finger-sim":
        verdict.differences.append("a chain-walk set must be bit-exact (its run passes none of "
                                   "the finger's CPU-dependent stages)")
        reached = summary_a["whole_chain_reached_in"], summary_b["whole_chain_reached_in"]
        verdict.figures.append(f"whole chain first reached in episode {reached[0]} vs "
                               f"{reached[1]}")
    else:
        means, tracked_means = agent_a["abstractor.means"], agent_b["abstractor.means"]
        match = matched_inskills(means, tracked_means)
        if match != list(range(len(match))):
            verdict.figures.append("inSkills matched by their means: " + ", ".join(
                f"I{i + 1}~I{j + 1}" for i, j in enumerate(match)))
        names, tracked_names = skills_of_means(a["config"], [means, tracked_means])
        verdict.figures.append(f"skills {','.join(names)} vs {','.join(tracked_names)}")
        changed = [f"I{i + 1} {names[i]} != I{j + 1} {tracked_names[j]}"
                   for i, j in enumerate(match) if names[i] != tracked_names[j]]
        if changed:
            verdict.differences.append("a matched inSkill found another skill: "
                                       + ", ".join(changed))
        visited = (counts_a.sum((0, 2, 3)) + counts_b.sum((0, 2, 3))) > 0
        values = greedy_values(agent_a, visited, len(match))
        tracked_values = greedy_values(agent_b, visited, len(match))
        verdict.figures.append("greedy values " + ", ".join(
            f"{values[i]:.3f}/{tracked_values[j]:.3f}" for i, j in enumerate(match)))
        off = [f"I{i + 1}" for i, j in enumerate(match)
               if abs(values[i] - tracked_values[j])
               > VALUE_TOLERANCE * max(abs(tracked_values[j]), 1e-12)]
        if off:
            verdict.differences.append(f"the greedy value of {', '.join(off)} differs by more "
                                       f"than {VALUE_TOLERANCE:.0%}")
        takeover = (summary_a["explorer_takeover_from"], summary_b["explorer_takeover_from"])
        verdict.figures.append(f"explorer took over at episode {takeover[0]} vs {takeover[1]} "
                               f"(tolerance +-{TAKEOVER_TOLERANCE})")
        if (takeover[0] is None) != (takeover[1] is None) or (
                takeover[0] is not None and abs(takeover[0] - takeover[1]) > TAKEOVER_TOLERANCE):
            verdict.differences.append("the explorer's takeover moved beyond the tolerance")
        if not evaluate:
            verdict.figures.append("task reward not evaluated")
        elif not verdict.differences:  # the evaluation only decides between the two others
            agree, text = rewards_agree(evaluation_rewards(a, episodes),
                                        evaluation_rewards(b, episodes))
            verdict.figures.append(text)
            if not agree:
                verdict.differences.append("the task reward differs beyond its 95% CI")
    if verdict.differences:
        verdict.level = DIFFERENT
    return verdict
