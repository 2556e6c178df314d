"""What a run on a continuous env reports at its end: the inSkills' success at reaching their
own clusters and, for a 2-D observation (MountainCar's position and velocity), the picture of
the observation plane coloured by cluster with each inSkill's greedy rollouts
(:mod:`tactile_rl.trainers.experiments.abstraction_picture`), as a run-loop callback."""

from __future__ import annotations

from pathlib import Path

from tactile_rl.trainers.run_loop import Callback, Run

PICTURE = "abstraction.png"


class AbstractionReport(Callback):
    """At the run's end, on a world with a state abstraction: ``summary`` (a line for the
    run's summary) and, for a 2-D observation, ``RUN/abstraction.png``.

    Args:
        rollouts: greedy rollouts per inSkill behind each success figure.
    """

    def __init__(self, rollouts: int = 10) -> None:
        self.rollouts = rollouts
        self.summary = ""
        self.picture: Path | None = None

    def on_end(self, run: Run) -> None:
        from tactile_rl.trainers.experiments.abstraction_picture import (
            draw_abstraction,
            inskill_success,
            observation_dims,
        )

        world = run.world
        if getattr(world, "state_abstraction", None) is None or run.agent.abstractor is None:
            return
        if observation_dims(world) == 2 and run.folder is not None:  # type: ignore[arg-type]
            self.picture = run.folder.path / PICTURE
            found = draw_abstraction(run.agent, world, self.picture,  # type: ignore[arg-type]
                                     rollouts=self.rollouts)
        else:
            found = inskill_success(run.agent, world, rollouts=self.rollouts)  # type: ignore[arg-type]
        reached = sorted({s for skill in found for s in skill.states_reached})
        self.summary = ("the inSkills' greedy rollouts reach their own clusters: "
                        + ", ".join(f"I{skill.inskill + 1} {skill.success:.2f}" for skill in found)
                        + f" ({self.rollouts} rollouts each; {len(reached)} abstract states "
                        f"reached)" + (f"; picture {self.picture}" if self.picture else ""))
