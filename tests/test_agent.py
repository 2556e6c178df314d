"""The curious agent: call-stack rules, samples, rewards and epsilon-greedy (DESIGN 2.1-2.4)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs.chain_world import ChainWalkWorld
from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent, Observation
from tactile_rl.agent.engine import EpisodeRunner
from tactile_rl.lspi import model_terms


class ScriptedWorld:
    """Each step moves one state right and reads the next scripted sensor value."""

    n_primitives = 2

    def __init__(self, sensors: list[int], n_states: int = 10) -> None:
        self.sensors = sensors
        self.n_states = n_states
        self.t = 0

    def reset(self) -> Observation:
        self.t = 0
        return Observation(0, torch.tensor(0), torch.tensor(0))

    def step(self, action: int) -> Observation:
        sensor = self.sensors[self.t]
        self.t += 1
        state = min(self.t, self.n_states - 1)
        return Observation(state, torch.tensor(sensor), torch.tensor(sensor))

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass


def scripted_agent(config: AgentConfig) -> CuriousAgent:
    """k = 2 inSkills over sensor values 0..9 (cluster 0: 0-4, cluster 1: 5-9), whose Q-values
    make G call I1, I1 call I2, and I2 step right."""
    abstractor = EqualDivision(2)
    abstractor.update(torch.arange(10))
    agent = CuriousAgent(10, 2, config, abstractor)
    layout = agent.layout
    agent.q.zero_()
    agent.q[layout.progressor, :, layout.inskill_action(0)] = 1.0
    agent.q[0, :, layout.inskill_action(1)] = 1.0
    agent.q[1, :, 1] = 1.0
    return agent


def run_scripted(agent: CuriousAgent, sensors: list[int]):
    tried = np.ones((10, agent.layout.n_actions), dtype=bool)
    return agent.runner.run(ScriptedWorld(sensors), agent.layout.progressor, agent.q.numpy(),
                            tried, epsilon=0.0)


def test_a_caller_never_cuts_its_callee_and_ends_when_the_call_returns():
    agent = scripted_agent(AgentConfig(k=2, tau_e=6, tau_z=6, epsilon=0.0))
    # I1's cluster (0) occurs at steps 1-2, I2's cluster (1) at step 3.
    record = run_scripted(agent, [0, 0, 7, 2, 2, 2])
    G = agent.layout.progressor
    # I2 ran 3 steps to its own event; I1 (its condition met during the call) ended with it.
    assert record.calls[0] == (0, 1, 3, "own")
    assert record.calls[1] == (G, 0, 3, "own")


def test_literal_reading_cuts_the_callee():
    agent = scripted_agent(AgentConfig(k=2, tau_e=6, tau_z=6, epsilon=0.0,
                                       caller_cuts_callee=True))
    record = run_scripted(agent, [0, 0, 7, 2, 2, 2])
    assert record.calls[0] == (0, 1, 1, "cut")
    assert record.calls[1] == (agent.layout.progressor, 0, 1, "own")


def test_tau_z_on_the_last_step_counts_as_tau_z_and_fails():
    agent = scripted_agent(AgentConfig(k=2, tau_e=3, tau_z=3, epsilon=0.0))
    record = run_scripted(agent, [7, 7, 7])  # I2 ends at once; I1 never sees cluster 0
    # G -> I1 -> I2 (1 step, own) -> I1 -> I2 again (step 2) -> I2 (step 3) ...
    assert record.calls[-1][:2] == (agent.layout.progressor, 0)
    assert record.calls[-1][3] == "tau_z"
    failures = np.stack(record.failure)
    assert failures[:, 0].sum() == 1  # I1's last (s, a) carries its failure
    i2 = agent.layout.inskill_action(1)
    last_i1_call = max(i for i, a in enumerate(record.action) if a == i2)
    assert failures[last_i1_call, 0] == 1


def test_a_call_cut_by_the_episode_end_is_recorded_without_penalty():
    agent = scripted_agent(AgentConfig(k=2, tau_e=3, tau_z=5, epsilon=0.0))
    record = run_scripted(agent, [7, 7, 7])
    assert record.calls[-1] == (agent.layout.progressor, 0, 3, "cut")
    assert np.stack(record.failure).sum() == 0


def test_tau_z_failure_applies_minus_w_f_to_the_model():
    config = AgentConfig(k=2, tau_e=3, tau_z=3, epsilon=0.0)
    agent = scripted_agent(config)
    record = run_scripted(agent, [7, 7, 7])
    agent.model.update_episode(record.samples())
    index = int(np.flatnonzero(np.stack(record.failure)[:, 0])[0])
    s, a = record.state[index], record.action[index]
    supported = agent.model.p[s, a] > 0
    # r_I1 saw v = 0 on that entry (from 0: stays 0), then -w_f on every supported s''.
    expected = torch.where(supported, -config.model.w_f, 0.0).double()
    torch.testing.assert_close(agent.model.r[0, s, a], expected)


@pytest.mark.parametrize("literal", [False, True])
def test_random_play_never_recurses_and_durations_add_up(literal, monkeypatch):
    config = AgentConfig(k=4, epsilon=1.0)
    if literal:
        config = config.literal()
    agent = CuriousAgent(20, 2, config, EqualDivision(4), seed=3)
    original = EpisodeRunner.choose
    layout = agent.layout

    def checked(self, module, state, on_stack, q, tried, epsilon):
        action = original(self, module, state, on_stack, q, tried, epsilon)
        if not layout.is_primitive(action):
            assert layout.module_of_action(action) not in on_stack
        assert self.allowed[module, action]
        return action

    monkeypatch.setattr(EpisodeRunner, "choose", checked)
    world = ChainWalkWorld(seed=3)
    for _ in range(30):
        record = agent.run_episode(world).record
        assert len(record.visited) == config.tau_e
        # The progressor has no primitives: its calls cover every step of the episode.
        assert sum(d for caller, _, d, _ in record.calls if caller == layout.progressor) \
            == config.tau_e
        durations = torch.tensor(record.duration)
        assert (durations[torch.tensor(record.action) < 2] == 1).all()
        assert all(called not in (caller,) for caller, called, _, _ in record.calls)


def test_explorer_untried_primitives_get_reward_one_and_terminate():
    agent = CuriousAgent(20, 2, AgentConfig(k=4), EqualDivision(4), seed=0)
    agent.run_episode(ChainWalkWorld(seed=0))
    result = agent.solve()
    untried = ~agent.model.tried
    untried[:, 2:] = False
    assert untried.any()
    assert torch.all(result.q[agent.layout.explorer][untried] == 1.0)


def test_progressor_reward_is_a_per_step_rate_on_a_hand_made_model():
    config = AgentConfig(k=2, gamma=0.9)
    agent = CuriousAgent(3, 2, config, EqualDivision(2))
    layout, model = agent.layout, agent.model
    call = layout.inskill_action(0)
    model.p[0, call, 2] = 1.0
    model.d[0, call, 2] = 4.0
    model.dq[0, 0, call, 2] = 0.05  # progress of I1 = |1.0 * 0.05|
    reward, termination = agent.module_rewards()
    terms = model_terms(model.p, model.d, reward, termination, gamma=0.9,
                        rate=[m == layout.progressor for m in range(layout.n_modules)])
    expected = 0.05 * (1 - 0.9**4) / (1 - 0.9)
    torch.testing.assert_close(terms.R_sa[layout.progressor, 0, call],
                               torch.tensor(expected, dtype=torch.float64))


def test_progressor_hands_over_to_the_explorer_below_r_x():
    config = AgentConfig(k=3, r_x=0.1)
    agent = CuriousAgent(4, 2, config, EqualDivision(3))
    layout, model = agent.layout, agent.model
    for m in [*range(3), layout.explorer]:
        action = layout.action_of_module(m)
        model.p[0, action, 1] = 1.0
        model.d[0, action, 1] = 5.0
    for j, progress in enumerate([0.04, 0.09, 0.02]):
        model.dq[j, 0, layout.inskill_action(j), 1] = progress
    greedy = agent.solve().policy[layout.progressor, 0]
    assert int(greedy) == layout.explorer_action
    model.dq[1, 0, layout.inskill_action(1), 1] = 0.3  # one inSkill still changing
    assert int(agent.solve().policy[layout.progressor, 0]) == layout.inskill_action(1)


def test_epsilon_greedy_prefers_untried_actions_then_uniform():
    agent = CuriousAgent(5, 2, AgentConfig(k=3), EqualDivision(3), seed=0)
    runner, layout = agent.runner, agent.layout
    q = np.zeros((layout.n_modules, 5, layout.n_actions))
    tried = np.ones((5, layout.n_actions), dtype=bool)
    tried[2, 1] = False
    picks = [runner.choose(0, 2, [layout.progressor, 0], q, tried, 1.0) for _ in range(200)]
    assert set(picks) == {1}
    tried[2, 1] = True
    picks = [runner.choose(0, 2, [layout.progressor, 0], q, tried, 1.0) for _ in range(3000)]
    # I1's available actions: both primitives and the other two inSkills.
    counts = np.bincount(picks, minlength=layout.n_actions)
    available = [0, 1, layout.inskill_action(1), layout.inskill_action(2)]
    assert counts[[a for a in range(layout.n_actions) if a not in available]].sum() == 0
    assert np.all(np.abs(counts[available] / 3000 - 0.25) < 0.04)
    # Greedy: ties broken at random among the best.
    q[0, 2, 0] = q[0, 2, 1] = 1.0
    greedy = {runner.choose(0, 2, [layout.progressor, 0], q, tried, 0.0) for _ in range(100)}
    assert greedy == {0, 1}


def test_agent_state_dict_round_trip_continues_identically():
    config = AgentConfig(k=4)
    a = CuriousAgent(20, 2, config, EqualDivision(4), seed=5)
    world_a = ChainWalkWorld(seed=5)
    for _ in range(5):
        a.run_episode(world_a)
    b = CuriousAgent(20, 2, config, EqualDivision(4), seed=99)
    b.load_state_dict(a.state_dict())
    world_b = ChainWalkWorld(seed=0)
    world_b.load_state_dict(world_a.state_dict())
    for _ in range(3):
        ra, rb = a.run_episode(world_a).record, b.run_episode(world_b).record
        assert ra.action == rb.action and ra.visited == rb.visited
    for key, value in a.state_dict().items():
        if isinstance(value, torch.Tensor):
            assert torch.equal(value, b.state_dict()[key]), key


def test_a_torchrl_rollout_with_the_agent_policy_equals_the_plain_loop():
    from envs.chain_walk import ChainWalkEnv
    from tactile_rl.agent.policy import agent_policy

    config = AgentConfig(k=4)
    plain = CuriousAgent(20, 2, config, EqualDivision(4), seed=11)
    world = ChainWalkWorld(seed=21)
    through_torchrl = CuriousAgent(20, 2, config, EqualDivision(4), seed=11)
    env = ChainWalkEnv(seed=21)
    policy = agent_policy(through_torchrl)
    for _ in range(12):
        expected = plain.run_episode(world).record
        rollout = env.rollout(config.tau_e, policy=policy, break_when_any_done=False)
        got = policy.module.end_episode(rollout[-1]["next"]).record
        assert got.action == expected.action and got.visited == expected.visited
        assert got.calls == expected.calls
    for key, value in plain.state_dict().items():
        if isinstance(value, torch.Tensor):
            assert torch.equal(value, through_torchrl.state_dict()[key]), key


class RewardingWorld(ScriptedWorld):
    """A :class:`ScriptedWorld` that also pays a scripted external reward at each step."""

    def __init__(self, sensors: list[int], rewards: list[float]) -> None:
        super().__init__(sensors)
        self.rewards = rewards

    def step(self, action: int) -> Observation:
        reward = self.rewards[self.t]
        observation = super().step(action)
        observation.external_reward = reward
        return observation


@pytest.mark.parametrize("share", [False, True])
def test_the_external_reward_is_added_to_the_inskills_that_made_the_rewarded_samples(share):
    config = AgentConfig(k=2, tau_e=2, tau_z=5, epsilon=0.0, share_external_reward=share,
                         ex_skill_actions="primitives+explorer+inskills")
    abstractor = EqualDivision(2)
    abstractor.update(torch.arange(10))
    agent = CuriousAgent(10, 2, config, abstractor, n_ex_skills=1)
    layout = agent.layout
    E = layout.ex_skill(0)
    agent.q.zero_()
    agent.q[E, :, layout.inskill_action(0)] = 1.0  # E calls I1,
    agent.q[0, :, layout.inskill_action(1)] = 1.0  # I1 calls I2,
    agent.q[1, :, 1] = 1.0  # I2 steps right.
    tried = np.ones((10, layout.n_actions), dtype=bool)
    # Step 1: cluster 0 (I1's) and the external reward, with E, I1, I2 on the stack.
    # Step 2: cluster 1 ends I2, then I1 (its cluster came in the call), then E (its goal).
    record = agent.runner.run(RewardingWorld([2, 7], [1.0, 0.0]), E, agent.q.numpy(),
                              tried, epsilon=0.0)
    assert record.calls == [(0, 1, 2, "own"), (E, 0, 2, "own")]
    rows = {(s, a): (r.tolist(), z.tolist()) for s, a, r, z in
            zip(record.state, record.action, record.reward, record.termination, strict=True)}
    paid = 1.0 if share else 0.0
    # Columns [I1, I2, E]. The step's sample was made by I2 (top of the stack) ...
    assert rows[(0, 1)] == ([1.0, paid, 1.0], [1.0, 0.0, 1.0])
    assert rows[(1, 1)] == ([0.0, 1.0, 0.0], [0.0, 1.0, 0.0])
    # ... the call of I2 by I1, which contains the rewarded step, by I1 ...
    assert rows[(0, layout.inskill_action(1))] == ([1.0 + paid, 1.0, 1.0], [1.0, 1.0, 1.0])
    # ... and the call of I1 by E, an exSkill: its own column carries the reward as always.
    assert rows[(0, layout.inskill_action(0))] == ([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
