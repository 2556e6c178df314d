"""The agent's acting policy as a TorchRL module for B agents (DESIGN 2.10).

``env.rollout(tau_e, policy=agent_policy(agent), break_when_any_done=False)`` runs one
curious episode of every agent through a TorchRL env with ``batch_size=[B]`` (or ``[]`` for
one agent); a TorchRL collector works alike. The policy is stateful: the call stacks live in
the agent's engine, which this module steps with the tensordict's observations. After the
rollout, :meth:`CuriousPolicy.end_episode` takes the last step's observations and runs the
end-of-episode learning, so everything goes through TorchRL's own loop.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import Tensor, nn

from tactile_rl.agent.agent import CURIOUS, CuriousAgent, EpisodeResult, top_module
from tactile_rl.agent.world import WorldStep


class CuriousPolicy(nn.Module):
    """``(state, sensor[, learn]) -> action`` for B agents, driving their call stacks.

    Args:
        agent: the agents that decide and learn (B = ``agent.size``).
        state_key: the tensordict key of the RL state (long, ``[*B]``).
        feature_dims: trailing feature dimensions per key (a spectrum ``[*B, F]`` has 1);
            keys not named hold one value per agent.

    The agent's ``sensor_key`` and ``learn_key`` name the other inputs. Curious mode only:
    task mode restarts the top module after its goal, which resets the world inside an
    episode; that needs the engine's own loop (``agent.run_episode``).
    """

    def __init__(self, agent: CuriousAgent, state_key: str = "state",
                 feature_dims: dict[str, int] | None = None) -> None:
        super().__init__()
        self.agent = agent
        self.state_key = state_key
        self.feature_dims = dict(feature_dims or {})
        self.in_keys = list(dict.fromkeys([state_key, agent.sensor_key, agent.learn_key]))
        self.started = False

    def _step(self, values: tuple[Tensor, ...]) -> WorldStep:
        inputs = dict(zip(self.in_keys, values, strict=True))
        B = self.agent.size
        state = inputs[self.state_key].reshape(B).numpy().astype(np.int64)
        observation = {key: value.reshape(B, *value.shape[value.dim() - self._trailing(key):])
                       for key, value in inputs.items()}
        return WorldStep(state, observation, np.zeros(B))

    def _trailing(self, key: str) -> int:
        """Feature dimensions of ``key`` beyond the batch (0 for scalars per agent)."""
        return self.feature_dims.get(key, 0)

    def forward(self, *values: Tensor) -> Tensor:
        agent, runner = self.agent, self.agent.runner
        step = self._step(values)
        if not self.started:
            top, epsilon = top_module(agent.layout, agent.config, CURIOUS)
            tried = (agent.model.counts.sum(dim=-1) > 0).numpy().copy()
            runner.begin(top, agent.q.numpy(), tried, epsilon, agent.streams, agent.abstractor,
                         step.state, agent.sensor_key, agent.learn_key)
            self.started = True
        else:
            runner.observe(step)
        shape = values[0].shape[: values[0].dim() - self._trailing(self.state_key)]
        return torch.from_numpy(runner.next_action()).reshape(shape)

    def end_episode(self, last: TensorDictBase) -> EpisodeResult:
        """Observe the last step (``rollout[..., -1]["next"]``), then learn."""
        if not self.started:
            raise RuntimeError("end_episode() before any step of the episode")
        self.agent.runner.observe(self._step(tuple(last.get(key) for key in self.in_keys)))
        self.started = False
        return self.agent.end_episode(self.agent.runner.finish())


def agent_policy(agent: CuriousAgent, state_key: str = "state",
                 feature_dims: dict[str, int] | None = None) -> TensorDictModule:
    """The agents as a ``TensorDictModule`` reading the state, the sensor (and what the
    abstractor learns from), writing ``action``.

    Args:
        feature_dims: trailing feature dimensions per key (a spectrum ``[*B, F]`` has 1);
            keys not named are one value per agent.
    """
    policy = CuriousPolicy(agent, state_key, feature_dims)
    return TensorDictModule(policy, in_keys=policy.in_keys, out_keys=["action"])
