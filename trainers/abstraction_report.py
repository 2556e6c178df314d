"""What a run on a continuous env reports at its end: the inSkills' success at reaching their
own clusters and a picture (:mod:`tactile_rl.trainers.experiments.abstraction_picture`): for
a 2-D observation (MountainCar's position and velocity) the observation plane coloured by
cluster with each inSkill's greedy rollouts; for more values (Acrobot, CartPole) the rollouts
projected on their two principal components. A run-loop callback."""

from __future__ import annotations

from pathlib import Path

from tactile_rl.trainers.run_loop import Callback, Run

PICTURE = "abstraction.png"


class AbstractionReport(Callback):
    """At the run's end, on a world with a state abstraction: ``summary`` (a line for the
    run's summary) and ``RUN/abstraction.png``.

    Args:
        rollouts: greedy rollouts per inSkill behind each success figure.
    """

    def __init__(self, rollouts: int = 10) -> None:
        self.rollouts = rollouts
        self.summary = ""
        self.picture: Path | None = None

    def on_end(self, run: Run) -> None:
        from tactile_rl.agent.torchrl_world import TorchRLWorld
        from tactile_rl.trainers.experiments.abstraction_picture import (
            draw_abstraction,
            draw_projected_abstraction,
            inskill_success,
            observation_dims,
        )

        world = run.world
        if (not isinstance(world, TorchRLWorld) or world.state_abstraction is None
                or run.agent.abstractor is None):
            return
        if run.folder is None:
            found = inskill_success(run.agent, world, rollouts=self.rollouts)
        else:
            self.picture = run.folder.path / PICTURE
            draw = draw_abstraction if observation_dims(world) == 2 else draw_projected_abstraction
            found = draw(run.agent, world, self.picture, rollouts=self.rollouts)
        reached = sorted({s for skill in found for s in skill.states_reached})
        self.summary = ("the inSkills' greedy rollouts reach their own clusters: "
                        + ", ".join(f"I{skill.inskill + 1} {skill.success:.2f}" for skill in found)
                        + f" ({self.rollouts} rollouts each; {len(reached)} abstract states "
                        f"reached)" + (f"; picture {self.picture}" if self.picture else ""))
