"""The curious agent: module kinds, call-stack execution and end-of-episode learning."""

from __future__ import annotations

from tactile_rl.agent.agent import CURIOUS, TASK, CuriousAgent, EpisodeResult
from tactile_rl.agent.config import AgentConfig
from tactile_rl.agent.engine import AgentEpisode, EpisodeRecord, EpisodeRunner
from tactile_rl.agent.layout import ModuleLayout
from tactile_rl.agent.policy import CuriousPolicy, agent_policy
from tactile_rl.agent.world import World, WorldStep

__all__ = ["CURIOUS", "TASK", "AgentConfig", "AgentEpisode", "CuriousAgent", "CuriousPolicy",
           "EpisodeRecord", "EpisodeResult", "EpisodeRunner", "ModuleLayout", "World",
           "WorldStep", "agent_policy"]
