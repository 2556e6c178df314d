"""``classify-surface`` (section 3.2.3): on the simulated finger, make a movement whose
spectrum is nearest the reference slide of the surface on the platform, among the seven
scripted classes (:mod:`tactile_rl.envs.finger_task`); the finger is repositioned after each
success. The inSkills that were on the call stack when the reward came get it added to their
own reward (``AgentConfig.share_external_reward``), so they adjust to the task."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tactile_rl.abstractors import make_abstractor
from tactile_rl.agent import AgentConfig, CuriousAgent, EpisodeResult
from tactile_rl.agent.skills import load_skills
from tactile_rl.envs.finger.scripted import record_scripted
from tactile_rl.envs.finger_observer import choose_channels
from tactile_rl.envs.finger_task import (
    CLASSES,
    SurfaceClassificationWorld,
    nearest_class,
    scripted_recordings,
)
from tactile_rl.envs.finger_world_config import FingerWorldConfig
from tactile_rl.trainers.options.exploit import TASK_EPISODES, TASK_SHARES_REWARD
from tactile_rl.trainers.run import ABSTRACTOR_SEED_OFFSET, TASK_WORLD_SEED_OFFSET
from tactile_rl.trainers.tasks.base import Task, task_agent_config

if TYPE_CHECKING:
    from tactile_rl.trainers.exploitation import ExploitConfig
    from tactile_rl.trainers.run_loop import Run


class ClassifySurface(Task):
    name, env = "classify-surface", "finger-sim"
    episodes = TASK_EPISODES[name]
    share_external_reward = TASK_SHARES_REWARD[name]
    fields = ("first_goal_step", "ex_skill_calls", "class_counts")
    """``class_counts``: the steps nearest each reference class (``CLASSES`` order);
    ``ex_skill_calls``: the modules the exSkill called."""

    def build(self, config: ExploitConfig, skills: dict[str, Any] | None,
              cache_dir: Path | None) -> tuple[CuriousAgent, SurfaceClassificationWorld]:
        """The skill set's finger (same channels and calibration) on the task's surface, or,
        from scratch, Table 1's finger agent with ``inskills`` untrained inSkills."""
        if skills is not None:
            saved = self.saved_run(skills)
            base, finger, kind = saved.agent, saved.finger, saved.abstractor_kind
            # The abstractor's clusters live in the skill set's spectrum: keep its channels.
            channels = tuple(skills.get("world", {}).get("channels", ())) or finger.channels
        elif config.surface is None:
            raise ValueError("classify-surface needs --surface (or --skills, whose surface is "
                             "then used)")
        else:
            base, finger, kind = (AgentConfig.finger(k=config.inskills), FingerWorldConfig(),
                                  "kmeans")
            channels = ()
        if skills is not None and not channels:  # the skill set's own calibration chose them
            calibration = record_scripted(finger.surface, finger.calibration_repetitions,
                                          seed=finger.calibration_seed, cache_dir=cache_dir)
            channels = choose_channels(calibration, finger.n_channels)
        repetitions = config.reference_repetitions or finger.calibration_repetitions
        recordings = scripted_recordings(repetitions, finger.calibration_seed, cache_dir)
        world_config = dataclasses.replace(finger, surface=config.surface or finger.surface,
                                           channels=channels, calibration_repetitions=repetitions)
        world = SurfaceClassificationWorld(
            world_config, seed=config.seed + TASK_WORLD_SEED_OFFSET, recordings=recordings,
            cache_dir=cache_dir,
            slides=recordings if config.slide_references == "scripted" else None)
        abstractor = None
        if base.k:
            abstractor = make_abstractor(kind, base.k, num_features=world.num_features,
                                         seed=config.seed + ABSTRACTOR_SEED_OFFSET)
        agent = CuriousAgent(world.n_states, world.n_primitives,
                             task_agent_config(config, base, share=True), abstractor,
                             n_ex_skills=1, seeds=config.seed, sensor_key="spectrum")
        if skills is not None:
            load_skills(agent, skills["agent"])
        return agent, world

    def extra_row(self, run: Run, result: EpisodeResult) -> dict[str, Any]:
        from tactile_rl.trainers.exploration import module_name

        world, batch = run.world, result.record
        assert isinstance(world, SurfaceClassificationWorld) and batch.learn is not None
        record = batch.agent(0)
        classes = nearest_class(batch.learn[0], world.class_references).tolist()
        steps = [i + 1 for i, c in enumerate(classes) if c == world.target]
        ex_skill = run.agent.layout.ex_skill(0)
        return {"first_goal_step": steps[0] if steps else "",
                "ex_skill_calls": ";".join(module_name(run.agent, called)
                                           for caller, called, _, _ in record.calls
                                           if caller == ex_skill),
                "class_counts": ";".join(str(classes.count(c)) for c in range(len(CLASSES)))}

    def read_row(self, row: dict[str, str]) -> dict[str, Any]:
        typed = super().read_row(row)
        typed["first_goal_step"] = int(row["first_goal_step"]) if row["first_goal_step"] else ""
        return typed

    def setup_line(self, config: ExploitConfig, cache_dir: Path | None) -> str | None:
        return (f"setting up: the reference movements of every surface "
                f"({'cached in ' + str(cache_dir) if cache_dir else 'not cached'}; recorded "
                f"first if absent) ...")

    def summary(self, rows: list[dict[str, Any]], config: ExploitConfig) -> str:
        total = sum(r["external_reward"] for r in rows)
        first = rows[:10]
        return (f"{total:.0f} correct classifications, {total / len(rows):.2f} per episode "
                f"({sum(r['external_reward'] for r in first) / len(first):.2f} in episodes "
                f"1-{len(first)})")


TASK = ClassifySurface()
