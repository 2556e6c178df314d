"""The agent's acting policy as a TorchRL-compatible module (DESIGN 2.10).

``env.rollout(tau_e, policy=agent_policy(agent), break_when_any_done=False)`` runs one curious
episode through a TorchRL env; the policy is stateful (the call stack lives in the agent's
runner). After the rollout, :meth:`CuriousPolicy.end_episode` observes the last step and does
the end-of-episode updates. The trainers use the faster plain loop for the same logic
(tested to give the same episode).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import Tensor, nn

from tactile_rl.agent.agent import CURIOUS, CuriousAgent, EpisodeResult
from tactile_rl.agent.world import Observation


class CuriousPolicy(nn.Module):
    """``(state, sensor) -> action`` for one unbatched env, driving the agent's call stack.

    Args:
        agent: the agent that decides and learns.
        mode: ``"curious"`` (the progressor on top). Task mode needs world resets inside the
            episode, which a rollout cannot do, so it stays with the plain loop.
        truth_from: which input the abstractor's update learns from (``"state"`` for the chain
            walk's EqualDivision, ``"sensor"`` elsewhere).
    """

    def __init__(self, agent: CuriousAgent, mode: str = CURIOUS,
                 truth_from: str = "state") -> None:
        super().__init__()
        if mode != CURIOUS:
            raise ValueError("CuriousPolicy runs curious episodes only; use run_episode for "
                             "task mode (the top module's restarts reset the world)")
        if truth_from not in ("state", "sensor"):
            raise ValueError(f"truth_from must be 'state' or 'sensor', got {truth_from!r}")
        self.agent = agent
        self.mode = mode
        self.truth_from = truth_from
        self.started = False

    def _observation(self, state: Tensor, sensor: Tensor) -> Observation:
        truth = state if self.truth_from == "state" else sensor
        return Observation(int(state), sensor, truth, 0.0)

    def forward(self, state: Tensor, sensor: Tensor) -> Tensor:
        runner = self.agent.runner
        if not self.started:
            self.agent.begin_episode(int(state), self.mode)
            self.started = True
        else:
            runner.observe(self._observation(state, sensor))
        return torch.tensor(runner.next_action(), dtype=torch.long)

    def end_episode(self, last: TensorDictBase) -> EpisodeResult:
        """Observe the last step (``rollout[-1]["next"]``), then update the agent."""
        if not self.started:
            raise RuntimeError("end_episode() before any step of the episode")
        self.agent.runner.observe(self._observation(last["state"], last["sensor"]))
        self.started = False
        return self.agent.end_episode(self.agent.runner.finish())


def agent_policy(agent: CuriousAgent, truth_from: str = "state") -> TensorDictModule:
    """The agent as a ``TensorDictModule`` reading ``state`` and ``sensor``, writing ``action``."""
    return TensorDictModule(CuriousPolicy(agent, truth_from=truth_from),
                            in_keys=["state", "sensor"], out_keys=["action"])
