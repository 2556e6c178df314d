"""The curious agent: module kinds, call-stack execution and end-of-episode learning.

Its names are imported when first used (:mod:`tactile_rl.lazy`), so importing
:mod:`tactile_rl.agent.config` alone does not import torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from tactile_rl.lazy import lazy_imports

if TYPE_CHECKING:
    from tactile_rl.agent.agent import CURIOUS, TASK, CuriousAgent, EpisodeResult
    from tactile_rl.agent.config import AgentConfig
    from tactile_rl.agent.engine import AgentEpisode, EpisodeRecord, EpisodeRunner
    from tactile_rl.agent.layout import ModuleLayout
    from tactile_rl.agent.policy import CuriousPolicy, agent_policy
    from tactile_rl.agent.world import World, WorldStep

__getattr__, __dir__ = lazy_imports(__name__, __file__)

__all__ = ["CURIOUS", "TASK", "AgentConfig", "AgentEpisode", "CuriousAgent", "CuriousPolicy",
           "EpisodeRecord", "EpisodeResult", "EpisodeRunner", "ModuleLayout", "World",
           "WorldStep", "agent_policy"]
