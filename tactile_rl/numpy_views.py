"""NumPy views of a module's buffers, made once: the core computes in NumPy, torch holds state.

The learning core keeps its state in CPU tensor buffers (so ``state_dict`` saves it) and
computes on NumPy views of them (compiled kernels, docs/design.md#one-engine). Making a view costs a
few microseconds (``nn.Module`` attribute lookup, ``Tensor.numpy``, a reshape), and one agent
episode needs dozens, which made them a large part of a single agent's time. A
:class:`BufferViews` module keeps the views it is asked for and drops them whenever a buffer
may have been replaced (any attribute assignment or ``register_buffer``, and
``.to()``/``.double()``/``_apply``); loading
a ``state_dict`` copies into the buffers in place, so views stay valid through it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from torch import nn

_CACHE = "_numpy_views"


class BufferViews(nn.Module):
    """An ``nn.Module`` whose NumPy views of its own buffers are made once."""

    def numpy_view(self, key: str, make: Callable[[], Any]) -> Any:
        """The view ``key`` (an array or a tuple of arrays), made by ``make()`` from this
        module's buffers the first time."""
        cache: dict[str, Any] | None = self.__dict__.get(_CACHE)
        if cache is None:
            cache = {}
            self.__dict__[_CACHE] = cache
        view = cache.get(key)
        if view is None:
            view = make()
            cache[key] = view
        return view

    def drop_numpy_views(self) -> None:
        """Forget every view (the next :meth:`numpy_view` makes it afresh)."""
        self.__dict__.pop(_CACHE, None)

    def __setattr__(self, name: str, value: Any) -> None:
        self.__dict__.pop(_CACHE, None)  # the assignment may replace a buffer
        super().__setattr__(name, value)

    def register_buffer(self, name: str, tensor: Any, persistent: bool = True) -> None:
        self.__dict__.pop(_CACHE, None)
        super().register_buffer(name, tensor, persistent)

    def _apply(self, fn: Any, recurse: bool = True) -> Any:
        self.__dict__.pop(_CACHE, None)  # .to(), .double() ... may replace every buffer
        return super()._apply(fn, recurse)
