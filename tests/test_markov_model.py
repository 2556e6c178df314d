"""The augmented Markov model against hand-computed updates (docs/design.md#model-updates)."""

from __future__ import annotations

import pytest
import torch

from tactile_rl.config import ModelConfig
from tactile_rl.markov_model import AugmentedMarkovModel


def samples(transitions, n_modules=1, failure=None):
    """transitions: (s, a, s', d, rewards, terminations) tuples."""
    s, a, s2, d, r, z = zip(*transitions, strict=True)
    out = {
        "state": torch.tensor(s), "action": torch.tensor(a), "next_state": torch.tensor(s2),
        "duration": torch.tensor(d, dtype=torch.float64),
        "reward": torch.tensor(r, dtype=torch.float64).reshape(len(s), n_modules),
        "termination": torch.tensor(z, dtype=torch.float64).reshape(len(s), n_modules),
    }
    if failure is not None:
        out["failure"] = torch.tensor(failure).reshape(len(s), n_modules)
    return out


def test_p_first_observation_then_w_p_rescaling():
    model = AugmentedMarkovModel(3, 1, 1, ModelConfig())
    model.update_episode(samples([(0, 0, 1, 1, 0, 0)]))
    assert model.p[0, 0].tolist() == [0.0, 1.0, 0.0]
    model.update_episode(samples([(0, 0, 2, 1, 0, 0)]))
    # (onehot(1) + 0.33 e_2) / 1.33
    torch.testing.assert_close(model.p[0, 0], torch.tensor([0.0, 1 / 1.33, 0.33 / 1.33],
                                                          dtype=torch.float64))
    model.update_episode(samples([(0, 0, 1, 1, 0, 0)]))
    expected = torch.tensor([0.0, (1 / 1.33 + 0.33) / 1.33, 0.33 / 1.33**2], dtype=torch.float64)
    torch.testing.assert_close(model.p[0, 0], expected, rtol=0, atol=1e-15)
    assert model.counts[0, 0].tolist() == [0.0, 2.0, 1.0]


def test_r_and_z_forget_from_zero_and_d_is_set_then_averaged():
    model = AugmentedMarkovModel(2, 1, 2, ModelConfig())
    model.update_episode(samples([
        (0, 0, 1, 3, [1, 0], [1, 0]),
        (0, 0, 1, 5, [1, 0], [0, 0]),
        (0, 0, 1, 5, [1, 1], [0, 0]),
    ], n_modules=2))
    # r: 0 -> 0.2 -> 0.36 -> 0.488 for module 0; module 1 sees 0, 0, 1 -> 0.2.
    torch.testing.assert_close(model.r[:, 0, 0, 1], torch.tensor([0.488, 0.2], dtype=torch.float64))
    # z: 0 -> 0.2 -> 0.16 -> 0.128.
    torch.testing.assert_close(model.z[0, 0, 0, 1], torch.tensor(0.128, dtype=torch.float64))
    # d: set to 3, then 3 + 0.2 (5 - 3) = 3.4, then 3.4 + 0.2 (5 - 3.4) = 3.72.
    torch.testing.assert_close(model.d[0, 0, 1], torch.tensor(3.72, dtype=torch.float64))


def test_failure_penalty_reaches_every_supported_successor():
    model = AugmentedMarkovModel(3, 1, 2, ModelConfig(w_f=0.1))
    model.update_episode(samples([
        (0, 0, 1, 1, [0, 0], [0, 0]),
        (0, 0, 2, 1, [0, 0], [0, 0]),
    ], n_modules=2, failure=[[False, False], [True, False]]))
    expected = torch.tensor([0.0, -0.1, -0.1], dtype=torch.float64)
    torch.testing.assert_close(model.r[0, 0, 0], expected)
    assert model.r[1].abs().sum() == 0


def test_pruning_clears_an_entry_when_p_falls_below_w_o():
    cfg = ModelConfig()
    model = AugmentedMarkovModel(3, 1, 1, cfg)
    model.update_episode(samples([(0, 0, 1, 1, 0, 0), (0, 0, 2, 4, 1, 1)]))
    # p(2) = 0.33/1.33 shrinks by 1/1.33 per further sample of s'=1; count by hand.
    p2, needed = 0.33 / 1.33, 0
    while p2 >= cfg.w_o:
        p2 /= 1.33
        needed += 1
    assert needed == 12
    model.update_episode(samples([(0, 0, 1, 1, 0, 0)] * (needed - 1)))
    assert model.p[0, 0, 2] > 0 and model.d[0, 0, 2] == 4.0
    model.update_episode(samples([(0, 0, 1, 1, 0, 0)]))
    assert model.p[0, 0].tolist() == [0.0, 1.0, 0.0]
    assert model.d[0, 0, 2] == 0 and model.r[0, 0, 0, 2] == 0 and model.z[0, 0, 0, 2] == 0
    assert model.counts[0, 0, 2] == 1.0  # raw counts are never forgotten


def test_q_delta_q_and_the_three_progress_forms():
    model = AugmentedMarkovModel(2, 2, 1, ModelConfig())
    # (0,0) -> 1 with reward 1; (1,1) -> 0 then -> 1 with rewards 1, 0.
    progress = model.update_episode(samples([
        (0, 0, 1, 1, 1, 0),
        (1, 1, 0, 1, 1, 0),
        (1, 1, 1, 1, 0, 0),
    ]))
    # r(0,0,1) = 0.2; r(1,1,0) = 0.2; r(1,1,1) = 0.  q = 0.2 r, so dq = 0.04, 0.04, 0.
    torch.testing.assert_close(model.q[0, 0, 0, 1], torch.tensor(0.04, dtype=torch.float64))
    torch.testing.assert_close(model.dq[0, 1, 1], torch.tensor([0.04, 0.0], dtype=torch.float64))
    p_110 = 1 / 1.33
    per_sa = {(0, 0): 1.0 * 0.04, (1, 1): p_110 * 0.04}
    torch.testing.assert_close(progress, torch.tensor([max(per_sa.values())], dtype=torch.float64))
    torch.testing.assert_close(model.progress("sum"),
                               torch.tensor([sum(per_sa.values())], dtype=torch.float64))
    torch.testing.assert_close(model.progress("mean"),
                               torch.tensor([sum(per_sa.values()) / 2], dtype=torch.float64))
    # A second episode with no samples: q keeps moving toward r, dq = 0.2 (r - q_old).
    model.update_episode({k: v[:0] for k, v in samples([(0, 0, 1, 1, 1, 0)]).items()})
    torch.testing.assert_close(model.dq[0, 0, 0, 1], torch.tensor(0.2 * (0.2 - 0.04),
                                                                  dtype=torch.float64))


def test_the_per_state_progress_sums_over_actions_and_next_states():
    model = AugmentedMarkovModel(2, 2, 1, ModelConfig(progress="per-state"))
    # State 0: both actions tried, (0,0) -> 1 and (0,1) -> 0, reward 1 each; state 1: (1,1)
    # -> 0 with reward 1, then -> 1 with reward 0.
    progress = model.update_episode(samples([
        (0, 0, 1, 1, 1, 0),
        (0, 1, 0, 1, 1, 0),
        (1, 1, 0, 1, 1, 0),
        (1, 1, 1, 1, 0, 0),
    ]))
    # r = 0.2 on the rewarded entries, q = 0.2 r, so dq = 0.04 there; p(0|1,1) = 1 / 1.33.
    r_0 = 1.0 * 0.04 + 1.0 * 0.04  # r_j(0): sum over a = 0, 1
    r_1 = (1 / 1.33) * 0.04 + (0.33 / 1.33) * 0.0
    torch.testing.assert_close(model.state_progress(),
                               torch.tensor([[r_0], [r_1]], dtype=torch.float64))
    torch.testing.assert_close(progress, torch.tensor([r_0], dtype=torch.float64))
    torch.testing.assert_close(model.progress("per-state"), progress)
    # The max form keeps the largest (s, a) alone: 0.04, half of r_j(0).
    torch.testing.assert_close(model.progress("max"), torch.tensor([0.04], dtype=torch.float64))


def test_batched_agents_match_single_agents():
    torch.manual_seed(0)
    n_agents, n, S, A, M = 3, 40, 5, 3, 2
    data = {
        "state": torch.randint(S, (n_agents, n)), "action": torch.randint(A, (n_agents, n)),
        "next_state": torch.randint(S, (n_agents, n)),
        "duration": torch.randint(1, 4, (n_agents, n)).double(),
        "reward": torch.rand(n_agents, n, M).double(),
        "termination": (torch.rand(n_agents, n, M) < 0.3).double(),
        "failure": torch.rand(n_agents, n, M) < 0.1,
        "valid": torch.rand(n_agents, n) < 0.8,
    }
    batched = AugmentedMarkovModel(S, A, M, ModelConfig(), batch_shape=(n_agents,))
    batched.update_episode(data)
    for i in range(n_agents):
        keep = data["valid"][i]
        single = AugmentedMarkovModel(S, A, M, ModelConfig())
        single.update_episode({k: v[i][keep] for k, v in data.items() if k != "valid"})
        for name in ("counts", "p", "d", "r", "z", "q", "dq"):
            torch.testing.assert_close(batched.dense(name)[i], single.dense(name),
                                       rtol=0, atol=0)


def test_state_dict_round_trip():
    model = AugmentedMarkovModel(3, 2, 1, ModelConfig())
    model.update_episode(samples([(0, 1, 2, 1, 1, 0), (2, 0, 1, 2, 0, 1)]))
    copy = AugmentedMarkovModel(3, 2, 1, ModelConfig())
    copy.load_state_dict(model.state_dict())
    for name, buffer in model.state_dict().items():
        assert torch.equal(copy.state_dict()[name], buffer), name


def test_bad_samples_and_config_are_named():
    model = AugmentedMarkovModel(3, 2, 1, ModelConfig())
    with pytest.raises(ValueError, match="next_state"):
        model.update_episode(samples([(0, 1, 3, 1, 0, 0)]))
    with pytest.raises(KeyError, match="termination"):
        model.update_episode({k: v for k, v in samples([(0, 1, 2, 1, 0, 0)]).items()
                              if k != "termination"})
    with pytest.raises(ValueError, match="w_p"):
        ModelConfig(w_p=1.5)
    with pytest.raises(ValueError, match="progress"):
        ModelConfig(progress="median")  # type: ignore[arg-type]


def random_samples(generator: torch.Generator, S: int, A: int, M: int, n: int) -> dict:
    return {"state": torch.randint(S, (n,), generator=generator),
            "action": torch.randint(A, (n,), generator=generator),
            "next_state": torch.randint(S, (n,), generator=generator),
            "duration": torch.randint(1, 4, (n,), generator=generator).double(),
            "reward": torch.rand(n, M, generator=generator),
            "termination": (torch.rand(n, M, generator=generator) < 0.3).double()}


def test_a_state_dict_holds_the_entries_and_a_loaded_copy_learns_on_identically():
    # Entries arrive out of order and the pool is repacked several times; the copy is laid out
    # afresh (rows packed in order). The dense views and every later update agree bit for bit.
    S, A, M = 12, 3, 2
    generator = torch.Generator().manual_seed(4)
    model = AugmentedMarkovModel(S, A, M, ModelConfig())
    for _ in range(5):
        model.update_episode(random_samples(generator, S, A, M, 40))
    state = model.state_dict()
    assert set(state) == {"shape", "entry", "entry_values"}
    assert state["shape"].tolist() == [1, S, A, M]
    assert len(state["entry"]) == int(model.entries()) == int((model.counts > 0).sum())
    counts = model.counts.reshape(-1)
    assert torch.equal(state["entry_values"][:, 0], counts[state["entry"]])  # c by its key
    copy = AugmentedMarkovModel(S, A, M, ModelConfig())
    copy.load_state_dict(state)
    more = random_samples(generator, S, A, M, 60)
    assert torch.equal(model.update_episode(more), copy.update_episode(more))
    for name in ("counts", "p", "d", "r", "z", "q", "dq"):
        assert torch.equal(model.dense(name), copy.dense(name)), name


def test_a_large_sparse_model_saves_only_what_it_has_seen():
    model = AugmentedMarkovModel(4096, 9, 1, ModelConfig())
    model.update_episode(samples([(0, 1, 2, 1, 1, 0), (2, 0, 4095, 2, 0, 1)]))
    state = model.state_dict()
    assert state["entry"].tolist() == [(0 * 9 + 1) * 4096 + 2, (2 * 9 + 0) * 4096 + 4095]
    assert sum(t.numel() * t.element_size() for t in state.values()) < 1000  # bytes


def test_a_state_of_another_model_or_a_damaged_one_is_refused_by_name():
    model = AugmentedMarkovModel(3, 2, 1, ModelConfig())
    model.update_episode(samples([(0, 1, 2, 1, 1, 0), (2, 0, 1, 2, 0, 1)]))
    with pytest.raises(RuntimeError, match=r"states 3 \(this model 4\)"):
        AugmentedMarkovModel(4, 2, 1, ModelConfig()).load_state_dict(model.state_dict())
    shuffled = model.state_dict()
    shuffled["entry"] = shuffled["entry"].flip(0)
    with pytest.raises(RuntimeError, match="not increasing keys"):
        AugmentedMarkovModel(3, 2, 1, ModelConfig()).load_state_dict(shuffled)
    with pytest.raises(RuntimeError, match=r"Missing key.*entry_values"):
        AugmentedMarkovModel(3, 2, 1, ModelConfig()).load_state_dict(
            {k: v for k, v in model.state_dict().items() if k != "entry_values"})
