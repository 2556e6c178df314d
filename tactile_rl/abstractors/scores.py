"""How well a clustering matches known labels: confusion matrix, purity, adjusted Rand index.

Used by ``tactile-rl cluster`` and the measurements that chose the signal defaults. Plain
numpy on integer label arrays; no labels are assumed to be ``0..n-1``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def confusion(clusters: ArrayLike, labels: ArrayLike) -> tuple[NDArray[np.int64], list, list]:
    """The contingency table of a clustering against labels.

    Args:
        clusters: ``[N]`` cluster of each sample.
        labels: ``[N]`` true label of each sample (any hashable values numpy can sort).

    Returns:
        ``(table [labels, clusters], label values, cluster values)``: ``table[i, j]`` counts
        the samples of the i-th label value that fell in the j-th cluster value.
    """
    clusters, labels = np.asarray(clusters), np.asarray(labels)
    if clusters.shape != labels.shape or clusters.ndim != 1:
        raise ValueError(f"clusters and labels must be two [N] arrays of one length, got "
                         f"{list(clusters.shape)} and {list(labels.shape)}")
    label_values, label_index = np.unique(labels, return_inverse=True)
    cluster_values, cluster_index = np.unique(clusters, return_inverse=True)
    table = np.zeros((len(label_values), len(cluster_values)), dtype=np.int64)
    np.add.at(table, (label_index, cluster_index), 1)
    return table, label_values.tolist(), cluster_values.tolist()


def purity(clusters: ArrayLike, labels: ArrayLike) -> float:
    """The share of samples whose cluster's majority label is their own (1 = pure clusters)."""
    table, _, _ = confusion(clusters, labels)
    return float(table.max(0).sum() / max(table.sum(), 1))


def adjusted_rand_index(clusters: ArrayLike, labels: ArrayLike) -> float:
    """Hubert and Arabie's (1985) adjusted Rand index: 1 for the same partition, about 0 for
    a random one (it can be negative).

    From the contingency table n_ij with row sums a_i, column sums b_j and N samples::

        ARI = (sum C(n_ij, 2) - E) / ((sum C(a_i, 2) + sum C(b_j, 2)) / 2 - E),
        E = sum C(a_i, 2) sum C(b_j, 2) / C(N, 2)
    """
    table, _, _ = confusion(clusters, labels)

    def pairs(counts: NDArray[np.int64]) -> float:
        return float((counts * (counts - 1) // 2).sum())

    n = int(table.sum())
    together, rows, cols = pairs(table), pairs(table.sum(1)), pairs(table.sum(0))
    expected = rows * cols / (n * (n - 1) / 2) if n > 1 else 0.0
    top = (rows + cols) / 2.0
    if top == expected:  # both partitions trivial (one cluster, or all singletons)
        return 1.0
    return (together - expected) / (top - expected)
