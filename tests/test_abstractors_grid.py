"""The grid abstractor's cells against hand-computed points, and B agents' abstractors side by
side (the per-agent abstractor)."""

from __future__ import annotations

import math

import pytest
import torch

from tactile_rl.abstractors import (
    GridAbstractor,
    KMeansAbstractor,
    PerAgentAbstractor,
    make_abstractor,
)
from tactile_rl.abstractors.grid import grid_cells, smallest_grid


def test_cells_of_a_bounded_box_by_hand():
    # MountainCar's box, 4 x 4: position cells of width 0.45, velocity cells of width 0.035
    grid = GridAbstractor(16, low=[-1.2, -0.07], high=[0.6, 0.07])
    points = torch.tensor([[-1.2, -0.07],    # the lowest corner: (0, 0)
                           [-0.5, 0.0],      # (-0.5 + 1.2) / 0.45 = 1.56 -> 1; 0.07/0.035 = 2
                           [0.6, 0.07],      # the upper edge belongs to the last cell: (3, 3)
                           [-0.76, -0.036],  # 0.44 / 0.45 -> 0; 0.034 / 0.035 -> 0
                           [0.2, -0.034],    # 1.4 / 0.45 = 3.1 -> 3; 0.036 / 0.035 -> 1
                           [5.0, -1.0]])     # outside: clipped into (3, 0)
    assert grid(points).tolist() == [0, 1 * 4 + 2, 15, 0, 3 * 4 + 1, 3 * 4 + 0]
    assert grid.coordinates(points).tolist() == [[0, 0], [1, 2], [3, 3], [0, 0], [3, 1], [3, 0]]


def test_cell_centres_are_classified_as_their_own_cell():
    grid = GridAbstractor(27, low=[0.0, -1.0, 10.0], high=[3.0, 2.0, 13.0])
    centres = grid.centres()
    assert centres.shape == (27, 3)
    assert centres[0].tolist() == [0.5, -0.5, 10.5] and centres[26].tolist() == [2.5, 1.5, 12.5]
    assert grid(centres.float()).tolist() == list(range(27))


def test_an_unbounded_dimension_is_divided_over_the_range_seen():
    # CartPole-like: position bounded [-4.8, 4.8], velocity unbounded
    grid = GridAbstractor(4, low=[-4.8, -math.inf], high=[4.8, math.inf])
    points = torch.tensor([[-1.0, -3.0], [1.0, 5.0]])
    assert grid(points).tolist() == [0, 2]  # before any update the velocity is one cell
    grid.update(torch.tensor([[0.0, -2.0], [0.0, 2.0]]))  # velocity range [-2, 2]: cut at 0
    assert grid(torch.tensor([[-1.0, -0.5], [-1.0, 0.5], [1.0, 9.0]])).tolist() == [0, 1, 3]
    grid.update(torch.tensor([[0.0, 6.0]]))  # the range grows to [-2, 6]: cut at 2
    assert grid(torch.tensor([[-1.0, 1.5], [-1.0, 2.5]])).tolist() == [0, 1]
    assert grid.low.tolist() == [-4.8, -2.0] and grid.high.tolist() == [4.8, 6.0]


def test_the_number_of_cells_must_be_a_power_of_the_dimension():
    assert grid_cells(16, 2) == 4 and grid_cells(16, 4) == 2 and grid_cells(64, 6) == 2
    with pytest.raises(ValueError, match="20 is not one: take 16 or 25"):
        grid_cells(20, 2)
    assert smallest_grid(2, 16) == 16 and smallest_grid(6, 16) == 64 and smallest_grid(3, 16) == 27
    with pytest.raises(ValueError, match="low < high"):
        GridAbstractor(4, low=[0.0, 1.0], high=[1.0, 1.0])
    with pytest.raises(ValueError, match="needs low"):
        make_abstractor("grid", 4)
    assert isinstance(make_abstractor("grid", 4, low=[0, 0], high=[1, 1]), GridAbstractor)


def test_grid_state_round_trip():
    grid = GridAbstractor(9, low=[0.0, -math.inf], high=[1.0, math.inf])
    grid.update(torch.tensor([[0.5, -3.0], [0.5, 3.0]]))
    copy = GridAbstractor(9, low=[0.0, -math.inf], high=[1.0, math.inf])
    copy.load_state_dict(grid.state_dict())
    x = torch.rand(50, 2) * torch.tensor([1.0, 8.0]) - torch.tensor([0.0, 4.0])
    assert torch.equal(copy(x), grid(x))
    with pytest.raises(ValueError, match="holds a 'grid' abstractor"):
        KMeansAbstractor(9, 2).load_state_dict(grid.state_dict())


def test_per_agent_members_see_what_they_would_alone():
    data = torch.randn(3, 40, 2, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    alone = [KMeansAbstractor(3, 2, seed=b, standardize=True) for b in range(3)]
    batch = PerAgentAbstractor([KMeansAbstractor(3, 2, seed=b, standardize=True)
                                for b in range(3)])
    assert batch.batch_shape == (3,) and batch.member_kind == "kmeans"
    for member, rows in zip(alone, data, strict=True):
        member.update(rows)
    batch.update(data)
    probe = torch.randn(3, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    assert batch(probe).tolist() == [int(m(probe[b:b + 1])) for b, m in enumerate(alone)]
    assert torch.equal(batch.centres(), torch.stack([m.centres() for m in alone]))
    copy = PerAgentAbstractor([KMeansAbstractor(3, 2, seed=9, standardize=True)
                               for _ in range(3)])
    copy.load_state_dict(batch.state_dict())
    assert torch.equal(copy(probe), batch(probe))
    with pytest.raises(ValueError, match="one row per member"):
        batch(probe[:2])
    with pytest.raises(ValueError, match="must be alike"):
        PerAgentAbstractor([KMeansAbstractor(3, 2), KMeansAbstractor(4, 2)])
