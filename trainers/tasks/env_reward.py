"""``env-reward``: learn an env's own task, its reward and its termination, with saved skills.

The exSkill's reward is the env's reward as it comes (negative step costs included, as in
CliffWalking and Taxi) and its goal is the env's own terminal state
(``AgentConfig.ex_skill_goal = "termination"``: FrozenLake's holes end it as its goal does;
a time limit's truncation does not). The env is ``--env`` (with ``--env-option``), or the
skill set's own. It may be another env than the one the skills were learned on when the two
agree in their states and primitives (the same grid with a goal added); a continuous env's
states are the skill set's own state abstraction, loaded with the skills.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tactile_rl.agent import AgentConfig, CuriousAgent, World
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.agent.skills import load_skills
from tactile_rl.trainers.options.exploit import TASK_EPISODES, TASK_SHARES_REWARD
from tactile_rl.trainers.run import TASK_WORLD_SEED_OFFSET
from tactile_rl.trainers.run_config import RunConfig
from tactile_rl.trainers.tasks.base import Task, task_agent_config

if TYPE_CHECKING:
    from tactile_rl.trainers.exploitation import ExploitConfig


def skill_set_shape(skills: dict[str, Any], k: int) -> tuple[int, int]:
    """The states and primitives a skill set was learned with (from its Q-values' shape)."""
    q = skills["agent"]["q"]
    calls = ModuleLayout(0, k).n_actions  # the call actions: every inSkill and the explorer
    return int(q.shape[-2]), int(q.shape[-1]) - calls


def check_own_task(env: str, option: str) -> None:
    """Refuse an env that has no reward and termination of its own (the chain walk, the
    finger: their tasks are ``chain-goal`` and ``classify-surface``)."""
    from tactile_rl.trainers.env_registry import entry_of

    if entry_of(env).name != "gym":
        raise ValueError(f"{option}: --task env-reward learns a gym:<ID> env's own reward and "
                         f"termination; {env} has none of its own (its tasks: chain-goal on "
                         f"chain-walk, classify-surface on finger-sim)")


class EnvReward(Task):
    name, env = "env-reward", None
    episodes = TASK_EPISODES[name]
    share_external_reward = TASK_SHARES_REWARD[name]

    def task_run(self, config: ExploitConfig, skills: dict[str, Any] | None) -> RunConfig:
        """The env the task runs on, as a run configuration (its world seeded apart from the
        agent, by ``TASK_WORLD_SEED_OFFSET``)."""
        saved = None if skills is None else self.saved_run(skills)
        env = config.env or (saved.env if saved is not None else None)
        if env is None:
            raise ValueError("--task env-reward needs --env ENV (or --skills, whose env is "
                             "then used)")
        check_own_task(env, "--env" if config.env else "--skills")
        base = saved.agent if saved is not None else AgentConfig(k=config.inskills)
        same_env = saved is not None and saved.env == env
        gym = config.gym if config.gym is not None else (
            saved.gym if same_env and saved is not None else None)
        values: dict[str, Any] = {"env": env, "seed": config.seed + TASK_WORLD_SEED_OFFSET,
                                  "agent": base, "gym": gym}
        if saved is not None and same_env:
            values.update(chain_walk=saved.chain_walk, finger=saved.finger,
                          abstractor=saved.abstractor)
        return RunConfig(**values)

    def build(self, config: ExploitConfig, skills: dict[str, Any] | None,
              cache_dir: Path | None) -> tuple[CuriousAgent, World]:
        from tactile_rl.trainers.run_factory import make_parts

        run_config = self.task_run(config, skills)
        parts = make_parts(run_config, None)
        world, base = parts.world, run_config.agent
        if skills is not None:
            saved = self.saved_run(skills)
            learned = skill_set_shape(skills, base.k)
            here = (world.n_states, world.n_primitives)
            if learned != here:
                raise ValueError(
                    f"the skill set was learned on {saved.env} with {learned[0]} states and "
                    f"{learned[1]} primitives; {run_config.env} has {here[0]} states and "
                    f"{here[1]} primitives: the skills cannot act there")
            abstraction = (skills.get("world") or {}).get("state_abstraction")
            own = getattr(world, "state_abstraction", None)
            if own is not None:  # the states are the skill set's abstraction's
                if abstraction is None:
                    raise ValueError(f"{run_config.env}'s states come from a state abstraction, "
                                     f"but the skill set holds none (a released set keeps no "
                                     f"world state: pass an exploration run's checkpoint)")
                try:
                    own.load_state_dict(abstraction)
                except ValueError as error:  # another observation (its size, its kind)
                    raise ValueError(f"the skill set was learned on {saved.env}, whose "
                                     f"observation {run_config.env}'s does not match: the "
                                     f"skills cannot see there ({error})") from None
        agent_config = dataclasses.replace(task_agent_config(config, base, share=False),
                                           ex_skill_goal="termination")
        agent = CuriousAgent(world.n_states, world.n_primitives, agent_config,
                             parts.abstractor if base.k else None, n_ex_skills=1,
                             seeds=config.seed, sensor_key=parts.sensor_key,
                             learn_key=parts.learn_key)
        if skills is not None:
            load_skills(agent, skills["agent"])
        return agent, world

    def summary(self, rows: list[dict[str, Any]], config: ExploitConfig) -> str:
        total = sum(r["external_reward"] for r in rows)
        first = rows[:10]
        ended = sum(int(r["goals"]) for r in rows)
        return (f"reward {total / len(rows):.3f} per episode "
                f"({sum(r['external_reward'] for r in first) / len(first):.3f} in episodes "
                f"1-{len(first)}); the env's terminal states reached {ended} times")


TASK = EnvReward()
