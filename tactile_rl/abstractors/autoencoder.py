"""The neural abstractor: a small MLP autoencoder with k-means in its latent space
(docs/design.md#abstractors).

At every update the autoencoder trains a few epochs on the same buffer of the last
observations that :class:`~tactile_rl.abstractors.kmeans.KMeansAbstractor` uses; the clusters
are k-means (the same Lloyd code) on the latent codes of the buffer.

Cluster identities stay stable across updates although the latent space moves with training:
k-means is warm-started from the latent mean of the points each cluster held *before* the
update (computed with the new encoder), so cluster j keeps the observations it had. The
first time, the best of a few greedy k-means++ seedings starts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn
from torch.nn.utils import skip_init

from tactile_rl.abstractors.base import Abstractor
from tactile_rl.abstractors.kmeans import as_observation_rows
from tactile_rl.abstractors.lloyd import KMeansResult, assign, fit_from_scratch, lloyd
from tactile_rl.abstractors.observation_buffer import ObservationBuffer
from tactile_rl.abstractors.standardisation import buffer_statistics
from tactile_rl.threads import one_thread_for_small_work


@dataclass(frozen=True)
class AutoencoderConfig:
    """The network and its training per update."""

    hidden: int = 64
    """Width of the hidden layer of the encoder and of the decoder."""
    latent: int = 8
    """Size of the latent code that is clustered."""
    epochs: int = 5
    """Passes over the buffer per update."""
    first_epochs: int = 20
    """Passes at the first update (from random weights, the code has further to go; it
    sets the clusters that later updates keep)."""
    batch_size: int = 100
    """Observations per gradient step."""
    lr: float = 3e-3
    """Adam learning rate."""
    max_iter: int = 100
    """Cap on Lloyd's assignment steps in the latent space."""
    n_init: int = 10
    """k-means++ seedings tried at the first clustering (the lowest inertia wins)."""

    def __post_init__(self) -> None:
        for name in ("hidden", "latent", "epochs", "first_epochs", "batch_size", "max_iter",
                     "n_init"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if not self.lr > 0.0:
            raise ValueError(f"lr must be > 0, got {self.lr!r}")


def _linear(n_in: int, n_out: int, generator: torch.Generator) -> nn.Linear:
    """An ``nn.Linear`` initialised like torch's default but from ``generator``."""
    layer = skip_init(nn.Linear, n_in, n_out)  # no draw from torch's global RNG
    bound = 1.0 / math.sqrt(n_in)
    with torch.no_grad():
        layer.weight.uniform_(-bound, bound, generator=generator)
        layer.bias.uniform_(-bound, bound, generator=generator)
    return layer


class AutoencoderAbstractor(Abstractor):
    """Clusters observations by warm-started k-means in an MLP autoencoder's latent space.

    With ``standardize`` (the default) inputs are z-scored per feature with the buffer's mean
    and standard deviation of the last update; without, they enter as they are. The encoder
    is ``D -> hidden -> latent`` and the decoder its mirror (tanh hidden units), trained
    with Adam on the mean squared reconstruction error. Training waits until the buffer
    holds k observations; until then ``forward`` labels every observation cluster 0 (the
    agent's first episode) and :meth:`predict` refuses.

    Seeded and deterministic: weights, minibatch order and k-means++ draw from the
    abstractor's own generator; torch's global RNG is never used. The ``state_dict`` holds the
    weights, the standardisation, the latent means, the buffer, the Adam state and the
    generator state, so a resumed run continues bit-exactly.

    Args:
        num_clusters: k.
        num_features: D, the length of one observation.
        config: Network and training parameters.
        buffer_size: How many of the last observations are kept (the paper: 500).
        seed: Seed of the generator.
        standardize: z-score the inputs with the buffer's statistics (on by default: an MLP
            on raw dB values near -100 trains poorly; README, "Clustering recordings").
    """

    kind = "autoencoder"

    feature_mean: Tensor  # [D] float32
    feature_std: Tensor  # [D] float32
    latent_means: Tensor  # [k, latent] float64
    trained: Tensor  # [] bool

    def __init__(self, num_clusters: int, num_features: int, *,
                 config: AutoencoderConfig | None = None, buffer_size: int = 500,
                 seed: int = 0, standardize: bool = True) -> None:
        super().__init__(num_clusters)
        self.config = config if config is not None else AutoencoderConfig()
        cfg = self.config
        self.buffer = ObservationBuffer(buffer_size, num_features)
        self.num_features = self.buffer.num_features
        self.generator = torch.Generator().manual_seed(int(seed))
        gen = self.generator
        self.encoder = nn.Sequential(_linear(self.num_features, cfg.hidden, gen), nn.Tanh(),
                                     _linear(cfg.hidden, cfg.latent, gen))
        self.decoder = nn.Sequential(_linear(cfg.latent, cfg.hidden, gen), nn.Tanh(),
                                     _linear(cfg.hidden, self.num_features, gen))
        self.optimizer = torch.optim.Adam(self.parameters(), lr=cfg.lr)
        self.register_buffer("feature_mean", torch.zeros(self.num_features))
        self.register_buffer("feature_std", torch.ones(self.num_features))
        self.register_buffer("latent_means",
                             torch.zeros(self.num_clusters, cfg.latent, dtype=torch.float64))
        self.register_buffer("trained", torch.tensor(False))
        self.standardize = bool(standardize)
        self.last_fit: KMeansResult | None = None
        """Diagnostics of the last latent k-means (iterations, reseeds); not saved."""
        self.last_loss: float | None = None
        """Mean reconstruction loss of the last epoch of the last update; not saved."""

    def encode(self, x: Tensor) -> Tensor:
        """``[N, D]`` observations -> ``[N, latent]`` codes (with the current standardisation)."""
        return self.encoder((x.to(torch.float32) - self.feature_mean) / self.feature_std)

    def forward(self, x: Tensor) -> Tensor:
        """``x`` ``[..., D]`` -> ``[...]`` long, the cluster of the nearest latent mean."""
        if x.dim() < 1 or x.shape[-1] != self.num_features:
            raise ValueError(f"observations must have shape [..., {self.num_features}], "
                             f"got {list(x.shape)}")
        if not bool(self.trained):
            return torch.zeros(x.shape[:-1], dtype=torch.long, device=x.device)
        one_thread_for_small_work(x.numel())
        with torch.no_grad():
            codes = self.encode(x.reshape(-1, self.num_features)).to(torch.float64)
            return assign(codes, self.latent_means).reshape(x.shape[:-1])

    @property
    def fitted(self) -> bool:
        return bool(self.trained)

    def update(self, observations: Tensor) -> None:
        """Add ``[N, D]`` observations, train a few epochs on the buffer, re-cluster."""
        self.buffer.extend(as_observation_rows(observations, self.num_features))
        data = self.buffer.contents()  # [n, D] float64, oldest first
        if data.shape[0] < self.num_clusters:
            return
        one_thread_for_small_work(data.numel())
        self._update(data)

    def _update(self, data: Tensor) -> None:
        previous = self(data) if bool(self.trained) else None  # [n] labels before training
        self._fit_standardisation(data)
        self._train(data.to(torch.float32),
                    self.config.epochs if bool(self.trained) else self.config.first_epochs)
        with torch.no_grad():
            codes = self.encode(data).to(torch.float64)  # [n, latent]
        if previous is None:
            result = fit_from_scratch(codes, self.num_clusters, self.generator,
                                      self.config.n_init, self.config.max_iter)
        else:
            init = self.latent_means.clone()
            counts = torch.bincount(previous, minlength=self.num_clusters)
            sums = torch.zeros_like(init).index_add_(0, previous, codes)
            held = counts > 0
            # Each cluster restarts where its previous members now lie; a cluster that held
            # nothing starts at its old mean (Lloyd reseeds it if it stays empty).
            init[held] = sums[held] / counts[held, None].to(torch.float64)
            result = lloyd(codes, init, self.config.max_iter)
        self.latent_means.copy_(result.means)
        self.trained.fill_(True)
        self.last_fit = result

    def _fit_standardisation(self, data: Tensor) -> None:
        if not self.standardize:  # mean 0, std 1 stay: the inputs enter unchanged
            return
        mean, std = buffer_statistics(data)
        self.feature_mean.copy_(mean.to(torch.float32))
        self.feature_std.copy_(std.to(torch.float32))

    def _train(self, data: Tensor, epochs: int) -> None:
        cfg = self.config
        n = data.shape[0]
        loss_sum, batches = 0.0, 0
        for _ in range(epochs):
            order = torch.randperm(n, generator=self.generator)
            loss_sum, batches = 0.0, 0
            for start in range(0, n, cfg.batch_size):
                batch = data[order[start:start + cfg.batch_size]]  # [b, D]
                target = (batch - self.feature_mean) / self.feature_std
                loss = nn.functional.mse_loss(self.decoder(self.encode(batch)), target)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                loss_sum += float(loss.detach())
                batches += 1
        self.last_loss = loss_sum / max(batches, 1)

    def centres(self) -> Tensor:
        """``[k, D]`` the decoded latent means, in observation units (for plots)."""
        with torch.no_grad():
            decoded = self.decoder(self.latent_means.to(torch.float32))
            return decoded * self.feature_std + self.feature_mean

    def get_extra_state(self) -> dict[str, Any]:
        return {**super().get_extra_state(), "num_features": self.num_features,
                "generator": self.generator.get_state(), "standardize": self.standardize,
                "optimizer": self.optimizer.state_dict()}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        super().set_extra_state(state)
        if state.get("num_features") != self.num_features:
            raise ValueError(f"this checkpoint's abstractor takes {state.get('num_features')} "
                             f"features, this one {self.num_features}")
        if bool(state.get("standardize", True)) != self.standardize:
            raise ValueError(f"this checkpoint's abstractor was made with standardize="
                             f"{bool(state.get('standardize', True))}, this one with "
                             f"standardize={self.standardize}")
        self.generator.set_state(state["generator"])
        self.optimizer.load_state_dict(state["optimizer"])
