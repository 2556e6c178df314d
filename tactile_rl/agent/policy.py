"""The agent's acting policy as a TorchRL module for B agents (docs/design.md#torchrl).

``env.rollout(tau_e, policy=agent_policy(agent), break_when_any_done=False)`` runs one
curious episode of every agent through a TorchRL env with ``batch_size=[B]`` (or ``[]`` for
one agent); a TorchRL collector works alike. The policy is stateful: the call stacks live in
the agent's engine, which this module steps with the tensordict's observations. After the
rollout, :meth:`CuriousPolicy.end_episode` takes the last step's observations and runs the
end-of-episode learning, so everything goes through TorchRL's own loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.data import Categorical, Composite

from tactile_rl.agent.agent import CURIOUS, CuriousAgent, EpisodeResult, top_module
from tactile_rl.agent.world import WorldStep


class CuriousPolicy(nn.Module):
    """``(state, sensor[, learn]) -> action`` for B agents, driving their call stacks.

    Args:
        agent: the agents that decide and learn (B = ``agent.size``).
        state_key: the tensordict key of the RL state (long, ``[*B]``).
        init_key: the key that marks a reset (TorchRL's ``InitTracker``: ``is_init``); with
            it, every reset starts a new episode, as a collector needs. Without it, the first
            call after :meth:`end_episode` does.
        feature_dims: trailing feature dimensions per key (a spectrum ``[*B, F]`` has 1);
            keys not named hold one value per agent.

    The agent's ``sensor_key`` and ``learn_key`` name the other inputs. Curious mode only:
    task mode restarts the top module after its goal, which resets the world inside an
    episode; that needs the engine's own loop (``agent.run_episode``).
    """

    def __init__(self, agent: CuriousAgent, state_key: str = "state",
                 feature_dims: dict[str, int] | None = None,
                 init_key: str | None = None) -> None:
        super().__init__()
        self.agent = agent
        self.state_key = state_key
        self.feature_dims = dict(feature_dims or {})
        self.init_key = init_key
        self._streams_at_start: dict[str, Any] = {}
        self.in_keys = list(dict.fromkeys([state_key, agent.sensor_key, agent.learn_key]))
        self.observation_keys = list(self.in_keys)
        if init_key is not None:
            self.in_keys.append(init_key)
        self.started = False

    def _step(self, values: tuple[Tensor, ...]) -> WorldStep:
        inputs = dict(zip(self.observation_keys, values[: len(self.observation_keys)],
                          strict=True))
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
        if self.init_key is not None and bool(values[-1].all()):  # a reset: a new episode
            if self.started and runner.t == 0:
                # An episode that observed no step leaves no trace: a collector calls the
                # policy once on its own to find its output keys; those draws are undone.
                agent.streams.load_state_dict(self._streams_at_start)
            self.started = False
        if not self.started:
            self._streams_at_start = agent.streams.state_dict()
            top, epsilon = top_module(agent.layout, agent.config, CURIOUS)
            tried = agent.model.recorded()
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
        self.agent.runner.observe(self._step(tuple(last.get(key)
                                                   for key in self.observation_keys)))
        self.started = False
        return self.agent.end_episode(self.agent.runner.finish())


def agent_policy(agent: CuriousAgent, state_key: str = "state",
                 feature_dims: dict[str, int] | None = None,
                 batch_shape: tuple[int, ...] | None = None,
                 init_key: str | None = None) -> TensorDictModule:
    """The agents as a ``TensorDictModule`` reading the state, the sensor (and what the
    abstractor learns from), writing ``action``.

    The module carries its output ``spec`` (the primitive index per agent), so a TorchRL
    collector takes its keys from it instead of calling the policy once to find them (a call
    would take a decision of the agents).

    Args:
        feature_dims: trailing feature dimensions per key (a spectrum ``[*B, F]`` has 1);
            keys not named are one value per agent.
        batch_shape: the env's batch shape (default ``[B]``, or ``[]`` for one agent).
        init_key: see :class:`CuriousPolicy` (``"is_init"`` with TorchRL's ``InitTracker``).
    """
    policy = CuriousPolicy(agent, state_key, feature_dims, init_key)
    module = TensorDictModule(policy, in_keys=policy.in_keys, out_keys=["action"])
    shape = batch_shape if batch_shape is not None else (
        (agent.size,) if agent.size > 1 else ())
    module.spec = Composite(action=Categorical(agent.layout.n_primitives, shape=shape,
                                               dtype=torch.long), shape=shape)
    return module
