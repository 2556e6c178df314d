"""The curious agent: call-stack rules, samples, rewards and epsilon-greedy
(docs/design.md#algorithm)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scripted_world import ScriptedWorld, scripted_agent

from tactile_rl.abstractors import EqualDivision
from tactile_rl.agent import AgentConfig, CuriousAgent
from tactile_rl.envs.chain_walk import ChainWalk
from tactile_rl.kernels import call_stack


def run_scripted(agent: CuriousAgent, sensors: list[int], rewards: list[float] | None = None,
                 top: int | None = None):
    """One episode of the scripted agent (every action counts as tried); agent 0's record."""
    tried = np.ones((1, 10, agent.layout.n_actions), dtype=bool)
    top = agent.layout.progressor if top is None else top
    record = agent.runner.run(ScriptedWorld([sensors], None if rewards is None else [rewards]),
                              top, agent.q.numpy(), tried, 0.0, agent.streams, agent.abstractor)
    return record, record.agent(0)


def samples_of(record) -> list[tuple]:
    n = int(record.count[0])
    return [(int(record.state[0, i]), int(record.action[0, i]), int(record.next_state[0, i]),
             float(record.duration[0, i]), record.reward[0, i].tolist(),
             record.termination[0, i].tolist(), record.failure[0, i].tolist())
            for i in range(n)]


def test_a_caller_never_cuts_its_callee_and_ends_when_the_call_returns():
    agent = scripted_agent(AgentConfig(k=2, tau_e=6, tau_z=6, epsilon=0.0))
    # I1's cluster (0) occurs at steps 1-2, I2's cluster (1) at step 3.
    _, episode = run_scripted(agent, [0, 0, 7, 2, 2, 2])
    G = agent.layout.progressor
    # I2 ran 3 steps to its own event; I1 (its condition met during the call) ended with it.
    assert episode.calls[0] == (0, 1, 3, "own")
    assert episode.calls[1] == (G, 0, 3, "own")


def test_literal_reading_cuts_the_callee():
    agent = scripted_agent(AgentConfig(k=2, tau_e=6, tau_z=6, epsilon=0.0,
                                       caller_cuts_callee=True))
    _, episode = run_scripted(agent, [0, 0, 7, 2, 2, 2])
    assert episode.calls[0] == (0, 1, 1, "cut")
    assert episode.calls[1] == (agent.layout.progressor, 0, 1, "own")


def test_samples_of_a_scripted_episode_by_hand():
    """Every sample of a 3-step episode, worked out from the rules by hand."""
    agent = scripted_agent(AgentConfig(k=2, tau_e=3, tau_z=5, epsilon=0.0))
    record, _ = run_scripted(agent, [0, 7, 7])
    I1, I2 = agent.layout.inskill_action(0), agent.layout.inskill_action(1)
    ok = [False, False]
    assert samples_of(record) == [
        # Step 1 (state 0): G calls I1, I1 calls I2, I2 steps right and sees cluster 0.
        (0, 1, 1, 1.0, [1.0, 0.0], [1.0, 0.0], ok),
        # Step 2 (state 1): cluster 1 ends I2 (own), then I1, whose cluster came in the call.
        (1, 1, 2, 1.0, [0.0, 1.0], [0.0, 1.0], ok),
        (0, I2, 2, 2.0, [1.0, 1.0], [1.0, 1.0], ok),
        (0, I1, 2, 2.0, [1.0, 1.0], [1.0, 1.0], ok),
        # Step 3 (state 2): G -> I1 -> I2 again; I2 ends at cluster 1, I1 goes on and is cut
        # by the episode end (no failure).
        (2, 1, 3, 1.0, [0.0, 1.0], [0.0, 1.0], ok),
        (2, I2, 3, 1.0, [0.0, 1.0], [0.0, 1.0], ok),
        (2, I1, 3, 1.0, [0.0, 1.0], [0.0, 1.0], ok),
    ]


def test_tau_z_on_the_last_step_counts_as_tau_z_and_fails():
    agent = scripted_agent(AgentConfig(k=2, tau_e=3, tau_z=3, epsilon=0.0))
    record, episode = run_scripted(agent, [7, 7, 7])  # I2 ends at once; I1 never sees 0
    assert episode.calls[-1][:2] == (agent.layout.progressor, 0)
    assert episode.calls[-1][3] == "tau_z"
    n = int(record.count[0])
    failures = record.failure[0, :n]
    assert failures[:, 0].sum() == 1  # I1's last (s, a) carries its failure
    i2 = agent.layout.inskill_action(1)
    last_i1_call = max(i for i in range(n) if record.action[0, i] == i2)
    assert failures[last_i1_call, 0]


def test_a_call_cut_by_the_episode_end_is_recorded_without_penalty():
    agent = scripted_agent(AgentConfig(k=2, tau_e=3, tau_z=5, epsilon=0.0))
    record, episode = run_scripted(agent, [7, 7, 7])
    assert episode.calls[-1] == (agent.layout.progressor, 0, 3, "cut")
    assert record.failure.sum() == 0


def test_tau_z_failure_applies_minus_w_f_to_the_model():
    config = AgentConfig(k=2, tau_e=3, tau_z=3, epsilon=0.0)
    agent = scripted_agent(config)
    record, _ = run_scripted(agent, [7, 7, 7])
    agent.model.update_episode(record.samples())
    index = int(np.flatnonzero(record.failure[0, : record.count[0], 0])[0])
    s, a = int(record.state[0, index]), int(record.action[0, index])
    supported = agent.model.p[0, s, a] > 0
    # r_I1 saw v = 0 on that entry (from 0: stays 0), then -w_f on every supported s''.
    expected = torch.where(supported, -config.model.w_f, 0.0).double()
    torch.testing.assert_close(agent.model.r[0, 0, s, a], expected)


def test_a_lost_window_takes_its_step_but_gives_no_cluster_and_no_sample():
    agent = scripted_agent(AgentConfig(k=2, tau_e=2, tau_z=5, epsilon=0.0))
    tried = np.ones((1, 10, agent.layout.n_actions), dtype=bool)

    class Lossy(ScriptedWorld):
        def step(self, action):
            step = super().step(action)
            step.valid = np.array([self.t[0] != 1])  # the first window is lost
            return step

    record = agent.runner.run(Lossy([[7, 7]]), agent.layout.progressor, agent.q.numpy(), tried,
                              0.0, agent.streams, agent.abstractor)
    episode = record.agent(0)
    assert episode.clusters == [-1, 1] and episode.lost_windows == 1
    assert episode.visited == [1, 2]
    # No sample from state 0's step; I2 (called at state 0, two steps) ends at its cluster.
    primitive_samples = [(s, a) for s, a, *_ in samples_of(record) if a < 2]
    assert primitive_samples == [(1, 1)]
    assert (0, 1, 2, "own") in episode.calls


def first_choice(agent: CuriousAgent, stack: list[int], state: int, q: np.ndarray,
                 tried: np.ndarray, epsilon: float) -> int:
    """The action the top of ``stack`` (modules, bottom first) chooses in ``state``."""
    runner, layout = agent.runner, agent.layout
    runner.begin(stack[0], q, tried, epsilon, agent.streams, None, np.array([state]))
    for module in stack[1:]:
        call_stack._push(0, module, layout.action_of_module(module), False, runner._frames())
    depth = int(runner.depth[0])
    primitive = int(runner.next_action()[0])
    if runner.depth[0] > depth:
        return int(runner.calling[0, depth])
    return primitive


def test_epsilon_greedy_prefers_untried_actions_then_uniform():
    agent = CuriousAgent(5, 2, AgentConfig(k=3), EqualDivision(3), seeds=0)
    layout = agent.layout
    G = layout.progressor
    q = np.zeros((1, layout.n_modules, 5, layout.n_actions))
    tried = np.ones((1, 5, layout.n_actions), dtype=bool)
    tried[0, 2, 1] = False
    picks = [first_choice(agent, [G, 0], 2, q, tried, 1.0) for _ in range(200)]
    assert set(picks) == {1}
    tried[0, 2, 1] = True
    picks = [first_choice(agent, [G, 0], 2, q, tried, 1.0) for _ in range(3000)]
    # I1's available actions: both primitives and the other two inSkills.
    counts = np.bincount(picks, minlength=layout.n_actions)
    available = [0, 1, layout.inskill_action(1), layout.inskill_action(2)]
    assert counts[[a for a in range(layout.n_actions) if a not in available]].sum() == 0
    assert np.all(np.abs(counts[available] / 3000 - 0.25) < 0.04)
    # Greedy: ties broken at random among the best.
    q[0, 0, 2, 0] = q[0, 0, 2, 1] = 1.0
    greedy = {first_choice(agent, [G, 0], 2, q, tried, 0.0) for _ in range(100)}
    assert greedy == {0, 1}


def test_a_module_on_the_stack_is_never_available():
    agent = CuriousAgent(5, 2, AgentConfig(k=3), EqualDivision(3), seeds=1)
    layout = agent.layout
    q = np.zeros((1, layout.n_modules, 5, layout.n_actions))
    tried = np.ones((1, 5, layout.n_actions), dtype=bool)
    # G -> I1 -> I2: I2 may take the primitives and I3, never I1 (on the stack) nor itself.
    picks = {first_choice(agent, [layout.progressor, 0, 1], 3, q, tried, 1.0)
             for _ in range(500)}
    assert picks == {0, 1, layout.inskill_action(2)}


def test_epsilon_actions_primitives_draws_only_primitives():
    agent = CuriousAgent(5, 2, AgentConfig(k=3, epsilon_actions="primitives"), EqualDivision(3),
                         seeds=2)
    layout = agent.layout
    q = np.zeros((1, layout.n_modules, 5, layout.n_actions))
    q[0, 0, :, layout.inskill_action(1)] = 1.0  # greedy I1 would call I2
    tried = np.ones((1, 5, layout.n_actions), dtype=bool)
    drawn = {first_choice(agent, [layout.progressor, 0], 2, q, tried, 1.0) for _ in range(300)}
    assert drawn == {0, 1}
    # The progressor has no primitives: its draws still go to its calls.
    drawn = {first_choice(agent, [layout.progressor], 2, q, tried, 1.0) for _ in range(300)}
    assert drawn == {layout.action_of_module(m) for m in (0, 1, 2, layout.explorer)}
    assert first_choice(agent, [layout.progressor, 0], 2, q, tried, 0.0) == \
        layout.inskill_action(1)


@pytest.mark.parametrize("literal", [False, True])
def test_random_play_durations_add_up(literal):
    config = AgentConfig(k=4, epsilon=1.0)
    if literal:
        config = config.literal()
    agent = CuriousAgent(20, 2, config, EqualDivision(4), seeds=3, learn_key="state")
    layout = agent.layout
    allowed = layout.static_actions()
    world = ChainWalk(seeds=[3])
    for _ in range(30):
        record = agent.run_episode(world).record
        episode = record.agent(0)
        assert len(episode.visited) == config.tau_e
        # The progressor has no primitives: its calls cover every step of the episode.
        assert sum(d for caller, _, d, _ in episode.calls if caller == layout.progressor) \
            == config.tau_e
        n = int(record.count[0])
        primitive = record.action[0, :n] < 2
        assert (record.duration[0, :n][primitive] == 1).all()
        for caller, called, _, _ in episode.calls:
            assert called != caller and allowed[caller, layout.action_of_module(called)]


def test_explorer_untried_primitives_get_reward_one_and_terminate():
    agent = CuriousAgent(20, 2, AgentConfig(k=4), EqualDivision(4), seeds=0, learn_key="state")
    agent.run_episode(ChainWalk(seeds=[0]))
    result = agent.solve()
    untried = ~agent.model.tried[0]
    untried[:, 2:] = False
    assert untried.any()
    assert torch.all(result.q[0, agent.layout.explorer][untried] == 1.0)


def test_progressor_reward_is_a_per_step_rate_on_a_hand_made_model():
    config = AgentConfig(k=2, gamma=0.9)
    agent = CuriousAgent(3, 2, config, EqualDivision(2))
    layout, model = agent.layout, agent.model
    call = layout.inskill_action(0)
    p, d, dq = model.p, model.d, model.dq
    p[0, 0, call, 2] = 1.0
    d[0, 0, call, 2] = 4.0
    dq[0, 0, 0, call, 2] = 0.05  # progress of I1 = |1.0 * 0.05|
    model.load_dense(p=p, d=d, dq=dq)
    q = agent.solve().q[0, layout.progressor]
    # The rate over the call's 4 steps; state 2 has no support, so V(2) = 0.
    expected = 0.05 * (1 - 0.9**4) / (1 - 0.9)
    torch.testing.assert_close(q[0, call], torch.tensor(expected, dtype=torch.float64))


def test_progressor_hands_over_to_the_explorer_below_r_x():
    config = AgentConfig(k=3, r_x=0.1)
    agent = CuriousAgent(4, 2, config, EqualDivision(3))
    layout, model = agent.layout, agent.model
    p, d, dq = model.p, model.d, model.dq
    for m in [*range(3), layout.explorer]:
        action = layout.action_of_module(m)
        p[0, 0, action, 1] = 1.0
        d[0, 0, action, 1] = 5.0
    for j, progress in enumerate([0.04, 0.09, 0.02]):
        dq[0, j, 0, layout.inskill_action(j), 1] = progress
    model.load_dense(p=p, d=d, dq=dq)
    greedy = agent.solve().policy[0, layout.progressor, 0]
    assert int(greedy) == layout.explorer_action
    dq[0, 1, 0, layout.inskill_action(1), 1] = 0.3  # one inSkill still changing
    model.load_dense(dq=dq)
    assert int(agent.solve().policy[0, layout.progressor, 0]) == layout.inskill_action(1)


def test_agent_state_dict_round_trip_continues_identically():
    config = AgentConfig(k=4)
    a = CuriousAgent(20, 2, config, EqualDivision(4), seeds=5, learn_key="state")
    world_a = ChainWalk(seeds=[5])
    for _ in range(5):
        a.run_episode(world_a)
    b = CuriousAgent(20, 2, config, EqualDivision(4), seeds=99, learn_key="state")
    b.load_state_dict(a.state_dict())
    world_b = ChainWalk(seeds=[0])
    world_b.load_state_dict(world_a.state_dict())
    for _ in range(3):
        ra, rb = a.run_episode(world_a).record, b.run_episode(world_b).record
        assert ra.agent(0) == rb.agent(0)
    for key, value in a.state_dict().items():
        if isinstance(value, torch.Tensor):
            assert torch.equal(value, b.state_dict()[key]), key


def test_a_torchrl_rollout_with_the_agent_policy_equals_the_engine_loop():
    from tactile_rl.agent.policy import agent_policy
    from tactile_rl.envs.chain_walk import ChainWalkEnv

    config = AgentConfig(k=4)
    seeds = [11, 12, 13]
    plain = CuriousAgent(20, 2, config, EqualDivision(4, batch_shape=[3]), seeds=seeds,
                         learn_key="state")
    world = ChainWalk(seeds=[21, 22, 23])
    through_torchrl = CuriousAgent(20, 2, config, EqualDivision(4, batch_shape=[3]),
                                   seeds=seeds, learn_key="state")
    env = ChainWalkEnv(batch_size=[3], seed=21)
    policy = agent_policy(through_torchrl)
    for _ in range(12):
        expected = plain.run_episode(world).record
        rollout = env.rollout(config.tau_e, policy=policy, break_when_any_done=False)
        got = policy.module.end_episode(rollout[:, -1]["next"]).record
        for b in range(3):  # a rollout's policy does not see rewards: curious mode needs none
            expected_b = dataclasses.replace(expected.agent(b), external_reward=0.0, goals=0)
            assert got.agent(b) == expected_b
    for key, value in plain.state_dict().items():
        if isinstance(value, torch.Tensor):
            assert torch.equal(value, through_torchrl.state_dict()[key]), key


@pytest.mark.parametrize("share", [False, True])
def test_the_external_reward_is_added_to_the_inskills_that_made_the_rewarded_samples(share):
    config = AgentConfig(k=2, tau_e=2, tau_z=5, epsilon=0.0, share_external_reward=share,
                         ex_skill_actions="primitives+explorer+inskills")
    agent = scripted_agent(config, n_ex_skills=1)
    layout = agent.layout
    E = layout.ex_skill(0)
    agent.q.zero_()
    agent.q[0, E, :, layout.inskill_action(0)] = 1.0  # E calls I1,
    agent.q[0, 0, :, layout.inskill_action(1)] = 1.0  # I1 calls I2,
    agent.q[0, 1, :, 1] = 1.0  # I2 steps right.
    # Step 1: cluster 0 (I1's) and the external reward, with E, I1, I2 on the stack.
    # Step 2: cluster 1 ends I2, then I1 (its cluster came in the call), then E (its goal).
    record, episode = run_scripted(agent, [2, 7], [1.0, 0.0], top=E)
    assert episode.calls == [(0, 1, 2, "own"), (E, 0, 2, "own")]
    rows = {(s, a): (r, z) for s, a, _, _, r, z, _ in samples_of(record)}
    paid = 1.0 if share else 0.0
    # Columns [I1, I2, E]. The step's sample was made by I2 (top of the stack) ...
    assert rows[(0, 1)] == ([1.0, paid, 1.0], [1.0, 0.0, 1.0])
    assert rows[(1, 1)] == ([0.0, 1.0, 0.0], [0.0, 1.0, 0.0])
    # ... the call of I2 by I1, which contains the rewarded step, by I1 ...
    assert rows[(0, layout.inskill_action(1))] == ([1.0 + paid, 1.0, 1.0], [1.0, 1.0, 1.0])
    # ... and the call of I1 by E, an exSkill: its own column carries the reward as always.
    assert rows[(0, layout.inskill_action(0))] == ([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])


def test_a_torchrl_collector_drives_the_agents_like_the_engine_loop():
    from torchrl.collectors import Collector
    from torchrl.envs import InitTracker, TransformedEnv

    from tactile_rl.agent.policy import agent_policy
    from tactile_rl.envs.chain_walk import ChainWalkEnv

    config = AgentConfig(k=3)
    plain = CuriousAgent(20, 2, config, EqualDivision(3, batch_shape=[2]), seeds=[5, 6],
                         learn_key="state")
    world = ChainWalk(seeds=[50, 51])
    collected = CuriousAgent(20, 2, config, EqualDivision(3, batch_shape=[2]), seeds=[5, 6],
                             learn_key="state")
    policy = agent_policy(collected, init_key="is_init")
    env = TransformedEnv(ChainWalkEnv(batch_size=[2], seed=50), InitTracker())
    collector = Collector(env, policy, frames_per_batch=2 * config.tau_e, total_frames=-1,
                          reset_at_each_iter=True)
    for episode, batch in enumerate(collector):  # one batch: one episode of both agents
        got = policy.module.end_episode(batch[:, -1]["next"]).record
        expected = plain.run_episode(world).record
        for b in range(2):
            assert got.agent(b).calls == expected.agent(b).calls
            assert got.agent(b).visited == expected.agent(b).visited
        if episode == 5:
            break
    collector.shutdown()
    assert torch.equal(plain.q, collected.q)
