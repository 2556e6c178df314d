"""A skill set's model merged into a task agent's (tactile_rl.agent.skills.merged_entries),
checked against the same merge done by hand on the dense arrays."""

from __future__ import annotations

import torch

from tactile_rl.agent.skills import merged_entries
from tactile_rl.config import ModelConfig
from tactile_rl.markov_model import AugmentedMarkovModel

S, A = 6, 3
QUANTITIES = ("counts", "p", "d", "r", "z", "q", "dq")


def trained(modules: int, seed: int) -> AugmentedMarkovModel:
    generator = torch.Generator().manual_seed(seed)
    model = AugmentedMarkovModel(S, A, modules, ModelConfig(), batch_shape=(2,))
    n = 30
    model.update_episode({
        "state": torch.randint(S, (2, n), generator=generator),
        "action": torch.randint(A, (2, n), generator=generator),
        "next_state": torch.randint(S, (2, n), generator=generator),
        "duration": torch.ones(2, n),
        "reward": torch.rand(2, n, modules, generator=generator),
        "termination": torch.rand(2, n, modules, generator=generator)})
    return model


def test_the_task_takes_the_shared_values_and_the_inskills_and_keeps_its_own_exskill():
    k = 2
    saved, task = trained(k, seed=0), trained(k + 1, seed=1)  # the task adds an exSkill
    state = task.state_dict()
    keys, values = merged_entries((state["entry"], state["entry_values"]),
                                  (saved.state_dict()["entry"],
                                   saved.state_dict()["entry_values"]), k)
    merged = AugmentedMarkovModel(S, A, k + 1, ModelConfig(), batch_shape=(2,))
    merged.load_state_dict({"shape": state["shape"], "entry": keys, "entry_values": values})
    for name in ("counts", "p", "d"):  # the whole transition model is the skill set's
        assert torch.equal(merged.dense(name), saved.dense(name)), name
    for name in ("r", "z", "q", "dq"):
        assert torch.equal(merged.dense(name)[:, :k], saved.dense(name)), name
        assert torch.equal(merged.dense(name)[:, k], task.dense(name)[:, k]), name
    # An entry only the task's exSkill knows stays (its other values zero); one neither knows
    # is absent.
    only_task = (task.dense("r")[:, k] != 0) & (saved.counts == 0)
    assert only_task.any()
    assert (merged.dense("counts")[only_task] == 0).all()
    assert len(keys) == int(((saved.counts != 0) | (task.dense("r_by_entry")[..., k:] != 0)
                             .any(-1) | (task.dense("z_by_entry")[..., k:] != 0).any(-1)
                             | (task.dense("q_by_entry")[..., k:] != 0).any(-1)
                             | (task.dense("dq_by_entry")[..., k:] != 0).any(-1)).sum())
