"""The tactile platform's abstractor: online k-means on the spectra (paper section 3.2.1).

"The abstractor used for distinguishing tactile events is a k-means clustering algorithm
(Lloyd, 1982) ... retrained every reinforcement learning episode on a buffer of the last 500
observations. Consistency of the cluster-means between each episode is enforced by
initializing the k-means training algorithm with the most recent cluster-means."
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from tactile_rl.abstractors.base import Abstractor
from tactile_rl.abstractors.lloyd import KMeansResult, assign, fit_from_scratch, lloyd
from tactile_rl.abstractors.observation_buffer import ObservationBuffer
from tactile_rl.abstractors.standardisation import buffer_statistics
from tactile_rl.threads import one_thread_for_small_work


def as_observation_rows(observations: Tensor, num_features: int) -> Tensor:
    """``[N, D]`` from ``[N, D]`` or a single ``[D]`` observation (clear error otherwise)."""
    if observations.dim() == 1:
        observations = observations[None]
    if observations.dim() != 2 or observations.shape[-1] != num_features:
        raise ValueError(f"observations must have shape [N, {num_features}] (or "
                         f"[{num_features}]), got {list(observations.shape)}")
    return observations


class KMeansAbstractor(Abstractor):
    """k-means over a buffer of the last observations, retrained at every update.

    The first training takes the best of ``n_init`` runs from greedy k-means++ seeds; every
    later one starts from the previous means, so cluster j keeps meaning the same kind of
    event. A cluster left empty is reseeded from the farthest point. Training waits until
    the buffer holds at least k observations; until then ``forward`` labels every observation
    cluster 0 (the agent must act before its first episode ends), while :meth:`predict`
    refuses. With ``standardize`` the distances are measured on features z-scored by the
    buffer's mean and standard deviation (recomputed at every update, saved in the
    ``state_dict``); ``means`` stay in observation units either way. All randomness comes
    from the abstractor's own ``torch.Generator`` (seeded by ``seed``), whose state is saved
    in the ``state_dict`` with the means and the buffer, so a resumed run continues
    bit-exactly.

    Args:
        num_clusters: k, the abstractor states y_1..y_k (one inSkill each; the paper: 3-5).
        num_features: D, the length of one observation (the finger: 3 channels x 63 bins).
        buffer_size: How many of the last observations are kept (the paper: 500). An update
            with more keeps only the last ``buffer_size`` (with a warning).
        max_iter: Cap on Lloyd's assignment steps per training.
        n_init: Seedings tried at the first training (the lowest inertia wins).
        seed: Seed of the generator (k-means++).
        standardize: Cluster per-feature z-scores (off by default: on the simulated finger's
            dB spectra it did not help; README, "Clustering recordings").

    Examples:
        >>> abstractor = KMeansAbstractor(2, 1, seed=0)
        >>> abstractor.update(torch.tensor([[0.0], [0.1], [5.0], [5.1]]))
        >>> abstractor(torch.tensor([[0.2], [4.9]])).tolist() in ([0, 1], [1, 0])
        True
    """

    kind = "kmeans"

    means: Tensor  # [k, D] float64
    trained: Tensor  # [] bool, whether the means have been fitted
    feature_mean: Tensor  # [D] float64 (with standardize only)
    feature_std: Tensor  # [D] float64 (with standardize only)

    def __init__(self, num_clusters: int, num_features: int, *, buffer_size: int = 500,
                 max_iter: int = 100, n_init: int = 10, seed: int = 0,
                 standardize: bool = False) -> None:
        super().__init__(num_clusters)
        if int(max_iter) != max_iter or max_iter < 1:
            raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        if int(n_init) != n_init or n_init < 1:
            raise ValueError(f"n_init must be an integer >= 1, got {n_init!r}")
        self.n_init = int(n_init)
        self.buffer = ObservationBuffer(buffer_size, num_features)
        self.num_features = self.buffer.num_features
        self.max_iter = int(max_iter)
        self.generator = torch.Generator().manual_seed(int(seed))
        self.register_buffer("means", torch.zeros(self.num_clusters, self.num_features,
                                                  dtype=torch.float64))
        self.register_buffer("trained", torch.tensor(False))
        self.standardize = bool(standardize)
        if self.standardize:  # only then: checkpoints without it keep loading
            self.register_buffer("feature_mean",
                                 torch.zeros(self.num_features, dtype=torch.float64))
            self.register_buffer("feature_std",
                                 torch.ones(self.num_features, dtype=torch.float64))
        self.last_fit: KMeansResult | None = None
        """Diagnostics of the last training (iterations, reseeds); not saved."""

    def forward(self, x: Tensor) -> Tensor:
        """``x`` ``[..., D]`` -> ``[...]`` long, the nearest mean's index."""
        if x.dim() < 1 or x.shape[-1] != self.num_features:
            raise ValueError(f"observations must have shape [..., {self.num_features}], "
                             f"got {list(x.shape)}")
        rows = x.reshape(-1, self.num_features).to(torch.float64)
        if not bool(self.trained):
            return torch.zeros(x.shape[:-1], dtype=torch.long, device=x.device)
        one_thread_for_small_work(rows.numel())
        return assign(self._scaled(rows), self._scaled(self.means)).reshape(x.shape[:-1])

    @property
    def fitted(self) -> bool:
        return bool(self.trained)

    def _scaled(self, x: Tensor) -> Tensor:
        """``x`` in the space the distances are measured in (z-scores with ``standardize``)."""
        return (x - self.feature_mean) / self.feature_std if self.standardize else x

    def update(self, observations: Tensor) -> None:
        """Add ``[N, D]`` observations to the buffer and retrain on it."""
        self.buffer.extend(as_observation_rows(observations, self.num_features))
        self.retrain()

    def retrain(self) -> None:
        """Fit the means to the buffer (warm-started from the previous means once trained)."""
        data = self.buffer.contents()  # [n, D], oldest first
        if data.shape[0] < self.num_clusters:
            return
        one_thread_for_small_work(data.numel())
        if self.standardize:
            mean, std = buffer_statistics(data)
            self.feature_mean.copy_(mean)
            self.feature_std.copy_(std)
        scaled = self._scaled(data)
        if bool(self.trained):  # the previous means, in the new statistics' units
            result = lloyd(scaled, self._scaled(self.means), self.max_iter)
        else:
            result = fit_from_scratch(scaled, self.num_clusters, self.generator,
                                      self.n_init, self.max_iter)
        means = result.means
        if self.standardize:
            means = means * self.feature_std + self.feature_mean
        self.means.copy_(means)
        self.trained.fill_(True)
        self.last_fit = result

    def centres(self) -> Tensor:
        """``[k, D]`` the cluster means (float64; zeros before the first training)."""
        return self.means.clone()

    def get_extra_state(self) -> dict[str, Any]:
        return {**super().get_extra_state(), "num_features": self.num_features,
                "generator": self.generator.get_state(), "standardize": self.standardize}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        super().set_extra_state(state)
        if state.get("num_features") != self.num_features:
            raise ValueError(f"this checkpoint's abstractor takes {state.get('num_features')} "
                             f"features, this one {self.num_features}")
        if bool(state.get("standardize", False)) != self.standardize:
            raise ValueError(f"this checkpoint's abstractor was made with standardize="
                             f"{bool(state.get('standardize', False))}, this one with "
                             f"standardize={self.standardize}")
        self.generator.set_state(state["generator"])
