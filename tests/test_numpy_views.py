"""Cached NumPy views of buffers: they write through, survive a state_dict load, and are made
afresh when a buffer may have been replaced."""

from __future__ import annotations

import numpy as np
import torch

from tactile_rl.numpy_views import BufferViews


class Holder(BufferViews):
    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("x", torch.zeros(3, dtype=torch.float64))

    def view(self) -> np.ndarray:
        return self.numpy_view("x", lambda: self.x.numpy())


def test_a_view_writes_through_and_survives_loading_a_state_dict():
    holder = Holder()
    holder.view()[1] = 5.0
    assert holder.x.tolist() == [0.0, 5.0, 0.0]
    holder.load_state_dict({"x": torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)})
    assert holder.view().tolist() == [1.0, 2.0, 3.0]  # load copies in place


def test_a_replaced_buffer_gets_a_new_view():
    holder = Holder()
    old = holder.view()
    holder.x = torch.ones(3, dtype=torch.float64)  # assignment replaces the buffer
    assert holder.view().tolist() == [1.0, 1.0, 1.0] and holder.view() is not old
    holder.register_buffer("x", torch.full((3,), 2.0, dtype=torch.float64))
    assert holder.view().tolist() == [2.0, 2.0, 2.0]
    holder.float()  # _apply replaces every buffer
    assert holder.view().dtype == np.float32
    holder.load_state_dict({"x": torch.tensor([7.0, 8.0, 9.0])}, assign=True)
    assert holder.view().tolist() == [7.0, 8.0, 9.0]
