"""B agents' abstractors side by side: one abstractor with batch shape ``[B]``.

k-means and the autoencoder hold one agent's state (a buffer, a generator, a network). For B
agents in lockstep each agent gets its own, and :class:`PerAgentAbstractor` presents them as
one abstractor whose row b is agent b's: ``forward`` classifies row b of the observations with
member b, ``update`` gives member b row b of the episode's observations. Member b sees
exactly what it would see alone (the same shapes, the same calls), so agent b's run does not
depend on the batch around it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import torch
from torch import Tensor, nn

from tactile_rl.abstractors.base import Abstractor


class PerAgentAbstractor(Abstractor):
    """Members of one kind and size, one per agent (row b of every input is member b's).

    Args:
        members: the agents' abstractors, each with batch shape ``()``.
    """

    kind = "per-agent"

    def __init__(self, members: Sequence[Abstractor]) -> None:
        if len(members) < 1:
            raise ValueError("a per-agent abstractor needs at least one member")
        first = members[0]
        super().__init__(first.num_clusters)
        for member in members:
            if (member.kind, member.num_clusters) != (first.kind, first.num_clusters):
                raise ValueError(f"the members must be alike: {first.kind} with "
                                 f"{first.num_clusters} clusters and {member.kind} with "
                                 f"{member.num_clusters}")
            if member.batch_shape != ():
                raise ValueError(f"each member serves one agent (batch shape ()), got "
                                 f"{member.batch_shape}")
        self.members = nn.ModuleList(members)
        self.member_kind = first.kind
        """The members' ``kind`` (``kmeans``, ``autoencoder``, ``grid``...)."""

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return (len(self.members),)

    def member(self, b: int) -> Abstractor:
        """Agent ``b``'s abstractor."""
        return cast(Abstractor, self.members[b])

    def _each(self) -> list[Abstractor]:
        return [cast(Abstractor, member) for member in self.members]

    def forward(self, x: Tensor) -> Tensor:
        """``x`` ``[B, ...]`` -> ``[B, ...]``: row b classified by member b."""
        self._check_rows(x)
        return torch.cat([member(x[b:b + 1]) for b, member in enumerate(self._each())])

    def update(self, observations: Tensor) -> None:
        """Member b learns from ``observations[b]`` (``[B, N, ...]``)."""
        self._check_rows(observations)
        for b, member in enumerate(self._each()):
            member.update(observations[b])

    def _check_rows(self, x: Tensor) -> None:
        if x.dim() < 1 or x.shape[0] != len(self.members):
            raise ValueError(f"a per-agent abstractor of {len(self.members)} members needs "
                             f"one row per member, got shape {list(x.shape)}")

    @property
    def fitted(self) -> bool:
        return all(member.fitted for member in self._each())

    def centres(self) -> Tensor:
        """``[B, ...]`` each member's :meth:`~Abstractor.centres`."""
        return torch.stack([member.centres() for member in self._each()])

    def get_extra_state(self) -> dict[str, Any]:
        return {**super().get_extra_state(), "member_kind": self.member_kind,
                "members": len(self.members)}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        super().set_extra_state(state)
        if (state.get("member_kind"), state.get("members")) != (self.member_kind,
                                                                len(self.members)):
            raise ValueError(f"this checkpoint holds {state.get('members')} "
                             f"{state.get('member_kind')} abstractors, this one "
                             f"{len(self.members)} {self.member_kind}")
