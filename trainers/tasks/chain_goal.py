"""``chain-goal`` (section 3.1.3): reach the paper's states 16-20 of the chain walk from
state 1; the exSkill ends at the goal and the episode continues from a reset."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent, EpisodeResult
from tactile_rl.agent.skills import load_skills
from tactile_rl.envs.chain_walk import ChainWalk, ChainWalkConfig
from tactile_rl.trainers.options.exploit import TASK_EPISODES, TASK_SHARES_REWARD
from tactile_rl.trainers.run import TASK_WORLD_SEED_OFFSET
from tactile_rl.trainers.tasks.base import Task, task_agent_config

if TYPE_CHECKING:
    from tactile_rl.trainers.exploitation import ExploitConfig
    from tactile_rl.trainers.run_loop import Run


class ChainGoal(Task):
    name, env = "chain-goal", "chain-walk"
    episodes = TASK_EPISODES[name]
    share_external_reward = TASK_SHARES_REWARD[name]
    fields = ("first_goal_step",)

    def build(self, config: ExploitConfig, skills: dict[str, Any] | None,
              cache_dir: Path | None) -> tuple[CuriousAgent, ChainWalk]:
        chain = ChainWalkConfig()
        base = AgentConfig(k=config.inskills)
        if skills is not None:
            saved = self.saved_run(skills)
            base = saved.agent
            if saved.chain_walk.n_states != chain.n_states:
                raise ValueError(f"the skill set was learned on {saved.chain_walk.n_states} "
                                 f"states; the task has {chain.n_states}")
        abstractor = EqualDivision(base.k) if base.k else None
        agent = CuriousAgent(chain.n_states, 2, task_agent_config(config, base, share=False),
                             abstractor, n_ex_skills=1, seeds=config.seed, learn_key="state")
        if skills is not None:
            load_skills(agent, skills["agent"])
        return agent, ChainWalk(chain, seeds=[config.seed + TASK_WORLD_SEED_OFFSET])

    def extra_row(self, run: Run, result: EpisodeResult) -> dict[str, Any]:
        record = result.record.agent(0)
        assert isinstance(run.world, ChainWalk)
        goals = run.world.config.goal_states
        steps = [i + 1 for i, s in enumerate(record.visited) if s in goals]
        return {"first_goal_step": steps[0] if steps else ""}

    def read_row(self, row: dict[str, str]) -> dict[str, Any]:
        typed = super().read_row(row)
        typed["first_goal_step"] = int(row["first_goal_step"]) if row["first_goal_step"] else ""
        return typed

    def summary(self, rows: list[dict[str, Any]], config: ExploitConfig) -> str:
        reached = sum(1 for r in rows if r["goals"])
        total = sum(r["external_reward"] for r in rows)
        return (f"the goal was reached in {reached} of {len(rows)} episodes; total external "
                f"reward {total:.0f}")


TASK = ChainGoal()
