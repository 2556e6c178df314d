"""When the inSkills of a curious exploration run stabilise, from the run's metrics rows.

The paper reads stabilisation off the progressor's behaviour: "the inSkill modules have
stabilized (i.e., all inSkills' intrinsic rewards < 0.1), and the agent executes the
exploration module" (section 3.1.2), and on the finger "after about 65 episodes, the inSkills
stabilize, and the exploring module takes over, with a few short exceptions" (section 3.2.2).

The reported stabilisation episode is :func:`explorer_takeover_from`: the first episode from
which the explorer has had the majority of the progressor's primitive steps over the last 10
episodes, and keeps it to the end of the run (short exceptions pass, as in the paper). It
watches what the progressor does, not the scale of its rewards. That matters on the finger:
with the ``max`` progress form (docs/design.md#progress) an inSkill's intrinsic reward is at most
w_q = 0.2 = r_x, so the reward criterion (:func:`rewards_below_r_x_from`) holds from episode 1
there; with Eq. 10's ``sum`` it never holds (docs/finger-curiosity.md has the numbers). The
reward criteria stay reported beside it.

Rows are the dicts of ``metrics.csv`` (strings, as :func:`csv.DictReader` gives them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

TAKEOVER_WINDOW = 10
"""Episodes per window of :func:`explorer_takeover_from` (a tenth of the finger's 100)."""
TAKEOVER_SHARE = 0.5
"""The explorer's share of the progressor's steps that counts as taking over (a majority)."""


def holds_from(flags: Sequence[bool], episodes: Sequence[int]) -> int | None:
    """The first of ``episodes`` from which every flag is True to the end (None if the last
    one is False or there are none)."""
    start = None
    for flag, episode in zip(flags, episodes, strict=True):
        if not flag:
            start = None
        elif start is None:
            start = episode
    return start


def episodes_of(rows: list[dict[str, str]]) -> list[int]:
    return [int(r["episode"]) for r in rows]


def has_explorer_steps(rows: list[dict[str, str]]) -> bool:
    """Whether every row has the ``explorer_steps`` column filled in."""
    return all(r.get("explorer_steps", "") != "" for r in rows)


def explorer_share(rows: list[dict[str, str]], tau_e: int) -> list[float]:
    """Per episode, the share of its ``tau_e`` primitive steps that the progressor spent in
    explorer calls (the ``explorer_steps`` column)."""
    if not has_explorer_steps(rows):
        raise ValueError("these metrics lack explorer_steps (a run made before the column "
                         "was added): rerun the exploration to measure the takeover")
    return [int(r["explorer_steps"]) / tau_e for r in rows]


def takeover_from(share: Sequence[float], episodes: Sequence[int],
                  window: int = TAKEOVER_WINDOW, threshold: float = TAKEOVER_SHARE
                  ) -> int | None:
    """The first episode from which the mean ``share`` over the last ``window`` episodes
    (the current one included; fewer at the start of the run) stays >= ``threshold`` to the
    end (None if it is below at the last episode).

    Examples:
        >>> takeover_from([0, 0, 0, 1, 1, 0, 1, 1], range(1, 9), window=3)
        5
    """
    means = running_means(share, window)
    return holds_from([m >= threshold for m in means], list(episodes))


def running_means(values: Sequence[float], window: int) -> list[float]:
    """Per episode, the mean of ``values`` over the last ``window`` episodes (the current one
    included; fewer at the start of the run)."""
    if window < 1:
        raise ValueError(f"window must be >= 1 episode, got {window!r}")
    values = list(values)
    return [sum(values[max(0, t + 1 - window):t + 1]) / min(t + 1, window)
            for t in range(len(values))]


def explorer_takeover_from(rows: list[dict[str, str]], tau_e: int,
                           window: int = TAKEOVER_WINDOW,
                           threshold: float = TAKEOVER_SHARE) -> int | None:
    """The stabilisation episode: from then on the explorer has had the majority of the
    progressor's steps over the last ``window`` episodes (:func:`takeover_from`)."""
    return takeover_from(explorer_share(rows, tau_e), episodes_of(rows), window, threshold)


def rewards_below_r_x_from(rows: list[dict[str, str]], k: int, r_x: float) -> int | None:
    """The first episode from which every inSkill's intrinsic reward stays below ``r_x`` to
    the end of the run (the paper's reward criterion; None if the last episode has one at or
    above it)."""
    below = [all(float(r[f"intrinsic_reward_{j}"]) < r_x for j in range(k)) for r in rows]
    return holds_from(below, episodes_of(rows))


def largest_reward(rows: list[dict[str, str]], k: int) -> list[float]:
    """Per episode, the largest inSkill intrinsic reward (0 without inSkills)."""
    return [max((float(r[f"intrinsic_reward_{j}"]) for j in range(k)), default=0.0)
            for r in rows]


def reward_mean_below_r_x_from(rows: list[dict[str, str]], k: int, r_x: float,
                               window: int = TAKEOVER_WINDOW) -> int | None:
    """The paper's reward criterion with its "few short exceptions": the first episode from
    which the mean over the last ``window`` episodes of the largest inSkill intrinsic reward
    stays below ``r_x`` to the end of the run."""
    means = running_means(largest_reward(rows, k), window)
    return holds_from([m < r_x for m in means], episodes_of(rows))


def first_all_below(rows: list[dict[str, str]], k: int, r_x: float) -> int | None:
    """The first episode in which every inSkill's intrinsic reward is below ``r_x``."""
    return next((int(r["episode"]) for r in rows
                 if all(float(r[f"intrinsic_reward_{j}"]) < r_x for j in range(k))), None)


def explorer_greedy_from(rows: list[dict[str, str]]) -> int | None:
    """The first episode from which the progressor's greedy choice at the episode start is
    the explorer in every remaining episode (None if it is not in the last one)."""
    return holds_from([r["progressor_greedy"] == "X" for r in rows], episodes_of(rows))


def names_settled_from(rows: list[dict[str, str]]) -> int | None:
    """The first episode from which every inSkill's nearest movement class (the finger's
    ``inskill_names`` column) is what it is at the end of the run."""
    if not rows or not rows[0].get("inskill_names"):
        return None
    final = rows[-1]["inskill_names"]
    return holds_from([r["inskill_names"] == final for r in rows], episodes_of(rows))


def stabilisation(rows: list[dict[str, str]], k: int, r_x: float, tau_e: int
                  ) -> dict[str, Any]:
    """Every stabilisation measure of a run, for a figure's JSON."""
    has_steps = has_explorer_steps(rows)
    share = explorer_share(rows, tau_e) if has_steps else []
    return {
        "explorer_takeover_from": (takeover_from(share, episodes_of(rows))
                                   if has_steps else None),
        "takeover_window": TAKEOVER_WINDOW, "takeover_share": TAKEOVER_SHARE,
        "explorer_share": share,
        "rewards_below_r_x_from": rewards_below_r_x_from(rows, k, r_x),
        "reward_mean_below_r_x_from": reward_mean_below_r_x_from(rows, k, r_x),
        "first_all_below_r_x": first_all_below(rows, k, r_x),
        "explorer_greedy_from": explorer_greedy_from(rows),
        "names_settled_from": names_settled_from(rows),
    }
