"""k-means: Lloyd's algorithm with k-means++ seeding and farthest-point reseeding
(docs/design.md#abstractors).

Plain functions on tensors, shared by :class:`~tactile_rl.abstractors.kmeans.KMeansAbstractor`
(on the observations) and
:class:`~tactile_rl.abstractors.autoencoder.AutoencoderAbstractor` (on latent codes). All
randomness comes from the caller's ``torch.Generator``; the computation is in float64.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor


class KMeansResult(NamedTuple):
    """The outcome of :func:`lloyd`."""

    means: Tensor
    """``[k, D]`` float64 cluster means."""
    labels: Tensor
    """``[N]`` long, the cluster of each point at the last assignment (its nearest mean
    when ``converged``)."""
    iterations: int
    """Assignment steps run (the last one changed nothing unless ``max_iter`` was hit)."""
    reseeded: int
    """How many times an empty cluster was reseeded from the farthest point."""
    converged: bool
    """Whether the assignment stopped changing within ``max_iter`` steps."""
    inertia: float
    """Sum of squared distances of the points to their cluster's mean."""


def squared_distances(x: Tensor, means: Tensor) -> Tensor:
    """``[N, k]`` squared Euclidean distances of ``x`` ``[N, D]`` to ``means`` ``[k, D]``."""
    d2 = (x * x).sum(-1, keepdim=True) - 2.0 * x @ means.T + (means * means).sum(-1)
    return d2.clamp_min_(0.0)


def assign(x: Tensor, means: Tensor) -> Tensor:
    """``[N]`` long, the index of the nearest mean (the first one on a tie)."""
    return squared_distances(x, means).argmin(-1)


def kmeans_plus_plus(x: Tensor, k: int, generator: torch.Generator,
                     local_trials: int | None = None) -> Tensor:
    """Greedy k-means++ seeding (Arthur and Vassilvitskii, 2007): ``[k, D]`` means from ``x``.

    The first mean is a uniformly drawn point. For each next one, ``local_trials``
    candidates are drawn with probability proportional to their squared distance to the
    nearest mean so far, and the candidate that leaves the smallest total squared distance
    is kept (plain k-means++ is ``local_trials = 1``; the default ``2 + floor(ln k)`` is the
    greedy variant's usual choice). In high dimensions plain k-means++ often puts two seeds
    in one cluster, because the many small within-cluster distances add up; the greedy step
    avoids most of those local minima.

    Args:
        x: ``[N, D]`` points, N >= k.
        k: Number of means.
        generator: The source of every draw.
        local_trials: Candidates per step (>= 1).
    """
    n = x.shape[0]
    if n < k:
        raise ValueError(f"k-means++ needs at least k = {k} points, got {n}")
    trials = 2 + int(math.log(k)) if local_trials is None else int(local_trials)
    if trials < 1:
        raise ValueError(f"local_trials must be >= 1, got {local_trials!r}")
    chosen = [int(torch.randint(n, (1,), generator=generator))]
    nearest = squared_distances(x, x[chosen[0]][None]).squeeze(-1)  # [N]
    for _ in range(1, k):
        weights = nearest.clone()
        if not bool(weights.sum() > 0.0):  # every point sits on a mean: draw uniformly
            weights = torch.ones(n, dtype=x.dtype)
            weights[chosen] = 0.0
        candidates = torch.multinomial(weights, trials, replacement=True, generator=generator)
        # [trials, N] the nearest squared distance if each candidate were added
        updated = torch.minimum(nearest[None], squared_distances(x[candidates], x))
        best = int(updated.sum(-1).argmin())
        chosen.append(int(candidates[best]))
        nearest = updated[best]
    return x[chosen].clone()


def _reseed_empty(x: Tensor, means: Tensor, labels: Tensor, d2: Tensor) -> int:
    """Give every empty cluster the point farthest from its own mean; in place. Returns count.

    Only points of clusters with more than one member are taken, so no cluster is emptied
    by a reseed. ``d2`` ``[N]`` is each point's squared distance to its mean.
    """
    k = means.shape[0]
    counts = torch.bincount(labels, minlength=k)
    empty = (counts == 0).nonzero().squeeze(-1).tolist()
    distance = d2.clone()
    for cluster in empty:
        donors = counts[labels] > 1  # [N] points that can leave their cluster
        candidates = torch.where(donors, distance, torch.full_like(distance, -1.0))
        point = int(candidates.argmax())
        if candidates[point] < 0.0:  # fewer distinct donors than clusters
            break
        counts[labels[point]] -= 1
        counts[cluster] += 1
        labels[point] = cluster
        means[cluster] = x[point]
        distance[point] = -1.0
    return len(empty)


def lloyd(x: Tensor, init_means: Tensor, max_iter: int = 100) -> KMeansResult:
    """Lloyd's algorithm (Lloyd, 1982) from ``init_means``.

    Alternates assignment to the nearest mean and recomputing the means until the assignment
    stops changing. A cluster left empty by an assignment is reseeded with the point farthest
    from its mean (docs/design.md#abstractors), which then belongs to it.

    Args:
        x: ``[N, D]`` points (N >= k).
        init_means: ``[k, D]`` starting means (the previous means for a warm start, so that
            cluster identities stay stable, or :func:`kmeans_plus_plus` the first time).
        max_iter: Cap on the assignment steps.

    Returns:
        The means, labels and counts (:class:`KMeansResult`).
    """
    x = x.to(torch.float64)
    means = init_means.to(torch.float64).clone()
    k = means.shape[0]
    if x.dim() != 2 or means.dim() != 2 or x.shape[1] != means.shape[1]:
        raise ValueError(f"x [N, D] and init_means [k, D] must agree in D, got "
                         f"{list(x.shape)} and {list(means.shape)}")
    if x.shape[0] < k:
        raise ValueError(f"k-means with k = {k} needs at least {k} points, got {x.shape[0]}")
    labels = torch.full((x.shape[0],), -1, dtype=torch.long)
    reseeded, converged, iterations = 0, False, 0
    while iterations < max_iter:
        iterations += 1
        d2 = squared_distances(x, means)  # [N, k]
        new_labels = d2.argmin(-1)
        reseeded += _reseed_empty(x, means, new_labels, d2.gather(1, new_labels[:, None])[:, 0])
        if torch.equal(new_labels, labels):
            converged = True
            break
        labels = new_labels
        counts = torch.bincount(labels, minlength=k).to(torch.float64)  # [k]
        sums = torch.zeros_like(means).index_add_(0, labels, x)  # [k, D]
        filled = counts > 0
        means[filled] = sums[filled] / counts[filled, None]
    inertia = float(squared_distances(x, means).gather(1, labels[:, None]).sum())
    return KMeansResult(means, labels, iterations, reseeded, converged, inertia)


def fit_from_scratch(x: Tensor, k: int, generator: torch.Generator, n_init: int = 10,
                     max_iter: int = 100) -> KMeansResult:
    """The best of ``n_init`` runs of Lloyd from greedy k-means++ seeds (lowest inertia).

    For the first training only; later ones warm-start from the previous means. In high
    dimensions with strong noise one seeding is often not enough: with 5 planted clusters in
    189 dimensions about 6.8 noise deviations apart, 40% of greedy seedings ended in a local
    minimum (another cluster split, two merged), always with a higher inertia than the
    planted partition; the best of 10 makes that rare (about 0.4^10).
    """
    if int(n_init) != n_init or n_init < 1:
        raise ValueError(f"n_init must be an integer >= 1, got {n_init!r}")
    best: KMeansResult | None = None
    for _ in range(int(n_init)):
        result = lloyd(x, kmeans_plus_plus(x, k, generator), max_iter)
        if best is None or result.inertia < best.inertia:
            best = result
    assert best is not None
    return best
