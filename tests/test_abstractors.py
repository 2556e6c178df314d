"""Abstractors: planted clusters, warm starts, reseeding, the common interface, checkpoints."""

from __future__ import annotations

import io
from collections.abc import Callable

import pytest
import torch
from tensordict import TensorDict

from tactile_rl.abstractors import (
    ABSTRACTORS,
    Abstractor,
    AutoencoderAbstractor,
    AutoencoderConfig,
    EqualDivision,
    KMeansAbstractor,
    ObservationBuffer,
    checkpoint_kind,
    make_abstractor,
)
from tactile_rl.abstractors.lloyd import kmeans_plus_plus, lloyd
from tactile_rl.abstractors.scores import adjusted_rand_index

FEATURES = 189  # the finger: 3 channels x 63 bins


def test_adjusted_rand_index_matches_known_values():
    # The textbook example: {0,0,1,1} against {0,0,1,2} gives 4/7.
    assert adjusted_rand_index(torch.tensor([0, 0, 1, 1]), torch.tensor([0, 0, 1, 2])) == \
        pytest.approx(4 / 7)
    truth = torch.randint(5, (2000,), generator=torch.Generator().manual_seed(0))
    assert adjusted_rand_index(truth, (truth + 3) % 5) == pytest.approx(1.0)  # a relabelling
    unrelated = torch.randint(5, (2000,), generator=torch.Generator().manual_seed(1))
    assert abs(adjusted_rand_index(truth, unrelated)) < 0.02


def planted_clusters(seed: int, n: int = 500, k: int = 5, dim: int = FEATURES,
                     spread: float = 0.35, shift: torch.Tensor | None = None,
                     centres: torch.Tensor | None = None):
    """``(x [n, dim], truth [n], centres [k, dim])``: unequal Gaussian clusters, unit noise.

    With ``spread`` 0.35 the centres lie about 6.8 noise deviations apart.
    """
    generator = torch.Generator().manual_seed(seed)
    if centres is None:
        centres = spread * torch.randn(k, dim, generator=generator, dtype=torch.float64)
    if shift is not None:
        centres = centres + shift
    weights = torch.linspace(1.0, 2.0, k, dtype=torch.float64)  # cluster sizes 1:2
    truth = torch.multinomial(weights, n, replacement=True, generator=generator)
    x = centres[truth] + torch.randn(n, dim, generator=generator, dtype=torch.float64)
    return x.to(torch.float32), truth, centres


def majority_label(truth: torch.Tensor, labels: torch.Tensor, k: int) -> list[int]:
    """For each planted cluster, the label most of its points got."""
    return [int(torch.bincount(labels[truth == j], minlength=k).argmax()) for j in range(k)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kmeans_recovers_planted_clusters(seed):
    x, truth, _ = planted_clusters(seed)
    abstractor = KMeansAbstractor(5, FEATURES, seed=seed)
    abstractor.update(x)
    labels = abstractor(x)
    assert adjusted_rand_index(truth, labels) >= 0.95
    assert abstractor.last_fit is not None and abstractor.last_fit.converged


def test_warm_started_retrain_on_shifted_data_keeps_the_labels():
    x, truth, centres = planted_clusters(0)
    abstractor = KMeansAbstractor(5, FEATURES, seed=0)
    abstractor.update(x)
    before = majority_label(truth, abstractor(x), 5)
    assert sorted(before) == list(range(5))
    # Every centre drifts by a quarter of the smallest centre distance; 500 new observations
    # replace the whole buffer.
    gap = torch.cdist(centres, centres).masked_fill(torch.eye(5, dtype=torch.bool), 1e9).min()
    direction = torch.randn(5, FEATURES, generator=torch.Generator().manual_seed(9),
                            dtype=torch.float64)
    shift = 0.25 * gap * direction / direction.norm(dim=-1, keepdim=True)
    moved, moved_truth, _ = planted_clusters(1, centres=centres, shift=shift)
    abstractor.update(moved)
    labels = abstractor(moved)
    assert adjusted_rand_index(moved_truth, labels) >= 0.95
    assert majority_label(moved_truth, labels, 5) == before
    # A cold start on the moved data is free to number the clusters differently: the
    # stability above comes from the warm start.
    cold_maps = set()
    for seed in range(4):
        cold = KMeansAbstractor(5, FEATURES, n_init=2, seed=seed)
        cold.update(moved)
        cold_maps.add(tuple(majority_label(moved_truth, cold(moved), 5)))
    assert len(cold_maps) > 1


def test_empty_cluster_is_reseeded_from_the_farthest_point():
    x = torch.tensor([[0.0], [0.1], [0.2], [10.0], [10.1], [20.0]], dtype=torch.float64)
    init = torch.tensor([[0.1], [10.0], [1000.0]], dtype=torch.float64)  # cluster 2 gets none
    result = lloyd(x, init)
    # The point farthest from its own mean is 20 (10 from the mean at 10): it seeds cluster 2.
    assert result.reseeded == 1 and result.converged
    assert result.labels.tolist() == [0, 0, 0, 1, 1, 2]
    torch.testing.assert_close(result.means[:, 0], torch.tensor([0.1, 10.05, 20.0],
                                                                dtype=torch.float64))


def test_abstractor_retrain_fills_a_cluster_stranded_far_away():
    # Well-separated clusters: with the stranded mean's points absorbed by a neighbour, the
    # farthest point lies in that merged pair, and Lloyd splits the pair again.
    x, truth, _ = planted_clusters(4, spread=1.0)
    abstractor = KMeansAbstractor(5, FEATURES, seed=0)
    abstractor.update(x)
    abstractor.means[2] = 1e3  # a mean no observation is near
    abstractor.retrain()
    assert abstractor.last_fit is not None and abstractor.last_fit.reseeded >= 1
    labels = abstractor(x)
    assert torch.bincount(labels, minlength=5).min() > 0
    assert adjusted_rand_index(truth, labels) >= 0.95


def test_kmeans_plus_plus_is_seeded_and_picks_data_points():
    x, _, _ = planted_clusters(0, n=100)
    x = x.to(torch.float64)
    first = kmeans_plus_plus(x, 5, torch.Generator().manual_seed(3))
    again = kmeans_plus_plus(x, 5, torch.Generator().manual_seed(3))
    assert torch.equal(first, again)
    assert all(bool((x == row).all(-1).any()) for row in first)
    with pytest.raises(ValueError, match="at least k = 5 points"):
        kmeans_plus_plus(x[:3], 5, torch.Generator())


def test_autoencoder_recovers_planted_clusters():
    x, truth, centres = planted_clusters(0)
    abstractor = AutoencoderAbstractor(5, FEATURES, seed=0)
    abstractor.update(x)
    assert adjusted_rand_index(truth, abstractor(x)) >= 0.9
    # Later updates keep the cluster numbering while the latent space moves.
    before = majority_label(truth, abstractor(x), 5)
    more, more_truth, _ = planted_clusters(5, n=100, centres=centres)
    abstractor.update(more)
    assert majority_label(truth, abstractor(x), 5) == before
    assert adjusted_rand_index(more_truth, abstractor(more)) >= 0.9
    assert abstractor.centres().shape == (5, FEATURES)


def test_autoencoder_leaves_the_global_rng_untouched():
    x, _, _ = planted_clusters(0, n=120, dim=20)
    state = torch.random.get_rng_state()
    abstractor = AutoencoderAbstractor(4, 20, seed=0)
    abstractor.update(x)
    abstractor(x)
    assert torch.equal(state, torch.random.get_rng_state())


def test_buffer_keeps_the_last_observations_in_order_and_round_trips():
    buffer = ObservationBuffer(5, 2)
    for start in range(0, 14, 3):  # 14 observations in uneven batches
        stop = min(start + 3, 14)
        buffer.extend(torch.arange(start, stop, dtype=torch.float32)[:, None].expand(-1, 2))
    assert len(buffer) == 5 and buffer.contents()[:, 0].tolist() == [9, 10, 11, 12, 13]
    with pytest.warns(UserWarning, match="keeps only the last 5.*the first 7 are dropped"):
        buffer.extend(torch.arange(100, 112, dtype=torch.float32)[:, None].expand(-1, 2))
    assert buffer.contents()[:, 1].tolist() == [107, 108, 109, 110, 111]
    copy = ObservationBuffer(5, 2)
    copy.load_state_dict(buffer.state_dict())
    assert torch.equal(copy.contents(), buffer.contents())
    with pytest.raises(ValueError, match="shape"):
        buffer.extend(torch.zeros(3, 4))


# --- the interface, parametrised over every implementation -----------------------------------

SMALL_AE = AutoencoderConfig(hidden=16, latent=3, epochs=3, batch_size=20)


def small_data(kind: str, seed: int) -> torch.Tensor:
    if kind == "equal-division":
        return torch.randint(20, (30,), generator=torch.Generator().manual_seed(seed))
    return planted_clusters(seed, n=40, k=4, dim=6, spread=2.0)[0]


FACTORIES: dict[str, Callable[[int], Abstractor]] = {
    "equal-division": lambda seed: EqualDivision(4),
    "kmeans": lambda seed: KMeansAbstractor(4, 6, buffer_size=60, seed=seed),
    "autoencoder": lambda seed: AutoencoderAbstractor(4, 6, buffer_size=60, seed=seed,
                                                      config=SMALL_AE),
}


def test_registry_names_every_abstractor():
    assert set(ABSTRACTORS) == {"equal-division", "kmeans", "autoencoder", "grid"}
    assert isinstance(make_abstractor("kmeans", 3, num_features=8), KMeansAbstractor)
    assert isinstance(make_abstractor("autoencoder", 3, num_features=8), AutoencoderAbstractor)
    with pytest.raises(ValueError, match="abstractor must be one of"):
        make_abstractor("gmm", 3)


@pytest.mark.parametrize("kind", list(FACTORIES))
def test_interface_outputs(kind):
    abstractor = FACTORIES[kind](0)
    assert abstractor.kind == kind and abstractor.num_clusters == 4
    x = small_data(kind, 0)
    before = abstractor(x)
    assert before.dtype == torch.long and (before == 0).all()  # untrained: all cluster 0
    abstractor.update(x)
    labels = abstractor(x)
    assert labels.dtype == torch.long and labels.shape == x.shape[:1]
    assert int(labels.min()) >= 0 and int(labels.max()) < 4 and labels.unique().numel() > 1
    assert abstractor.centres().shape[0] == 4
    module = abstractor.as_module("sensor")
    out = module(TensorDict(sensor=x, batch_size=[x.shape[0]]))
    assert torch.equal(out["cluster"], labels)


def save_and_load(abstractor: Abstractor) -> dict:
    buffer = io.BytesIO()
    torch.save(abstractor.state_dict(), buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


@pytest.mark.parametrize("kind", list(FACTORIES))
def test_state_dict_round_trip_resumes_exactly(kind):
    original = FACTORIES[kind](0)
    for seed in range(3):
        original.update(small_data(kind, seed))
    state = save_and_load(original)
    resumed = FACTORIES[kind](123)  # another seed: the generator state must come from the file
    resumed.load_state_dict(state)
    probe = small_data(kind, 10)
    assert torch.equal(original(probe), resumed(probe))
    for seed in range(20, 23):  # and the future updates agree bit for bit
        original.update(small_data(kind, seed))
        resumed.update(small_data(kind, seed))
        assert torch.equal(original(probe), resumed(probe))
    for (name, a), (_, b) in zip(original.state_dict().items(), resumed.state_dict().items(),
                                 strict=True):
        if isinstance(a, torch.Tensor):
            assert torch.equal(a, b), name


@pytest.mark.parametrize("kind", list(FACTORIES))
def test_loading_another_kind_is_a_clear_error(kind):
    saved = FACTORIES[kind](0)
    saved.update(small_data(kind, 0))
    state = save_and_load(saved)
    assert checkpoint_kind(state) == kind
    assert checkpoint_kind({f"abstractor.{k}": v for k, v in state.items()},
                           prefix="abstractor.") == kind
    with pytest.raises(ValueError, match="no abstractor state"):
        checkpoint_kind({"weight": torch.zeros(1)})
    for other in FACTORIES:
        if other == kind:
            continue
        with pytest.raises(ValueError, match=f"holds a '{kind}' abstractor, not '{other}'"):
            FACTORIES[other](0).load_state_dict(state)


def test_mismatched_feature_count_is_a_clear_error():
    saved = KMeansAbstractor(4, 6)
    saved.update(small_data("kmeans", 0))
    with pytest.raises((ValueError, RuntimeError), match="6"):
        KMeansAbstractor(4, 7).load_state_dict(save_and_load(saved))
    with pytest.raises(ValueError, match=r"observations must have shape \[N, 6\]"):
        saved.update(torch.zeros(3, 7))
