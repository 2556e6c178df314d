"""EqualDivision: the chain walk's regions, batched and scalar paths."""

from __future__ import annotations

import torch

from tactile_rl.abstractors import EqualDivision


def test_regions_grow_with_the_states_seen():
    abstractor = EqualDivision(4)
    assert abstractor(torch.tensor(7)).item() == 0  # nothing seen yet
    abstractor.update(torch.arange(10))
    assert abstractor.boundaries().tolist() == [0.0, 2.5, 5.0, 7.5, 10.0]
    abstractor.update(torch.tensor([19]))
    assert abstractor(torch.arange(20)).tolist() == [0] * 5 + [1] * 5 + [2] * 5 + [3] * 5
    assert abstractor(torch.tensor([-3, 40])).tolist() == [0, 3]  # clipped into the range


def test_scalar_path_equals_the_tensor_path():
    abstractor = EqualDivision(7)
    abstractor.update(torch.tensor([2, 13]))
    values = torch.arange(-2, 20)
    assert [abstractor(v).item() for v in values] == abstractor(values).tolist()


def test_batched_agents_have_their_own_ranges():
    abstractor = EqualDivision(2, batch_shape=(2,))
    abstractor.update(torch.tensor([[0, 3], [0, 9]]))
    assert abstractor(torch.tensor([3, 3])).tolist() == [1, 0]
