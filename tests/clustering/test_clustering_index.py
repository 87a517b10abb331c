"""Nearest-cluster index: exact neighbours, Annoy vs exact, k-nearest vote, thresholds."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from ped_pipeline.clustering import (
    REJECTED,
    build_index,
    compare_with_exact,
    exact_neighbours,
    leave_one_out_distances,
    threshold_from_rule,
)

RNG = np.random.default_rng(7)
ITEMS = RNG.normal(size=(150, 5))
QUERIES = RNG.normal(size=(40, 5))
LABELS = np.arange(150) % 4  # four clusters, no noise
IDS = np.array([f"r/P{i}#0" for i in range(150)])


@pytest.mark.parametrize(
    ("metric", "scipy_metric"),
    [("euclidean", "euclidean"), ("manhattan", "cityblock"), ("angular", "cosine")],
)
@pytest.mark.parametrize("k", [1, 3])
def test_exact_neighbours_match_brute_force_in_small_blocks(metric, scipy_metric, k):
    full = cdist(QUERIES, ITEMS, scipy_metric)
    if metric == "angular":
        full = np.sqrt(2 * full)  # Annoy's angular distance: sqrt(2 (1 − cos))
    idx, dist = exact_neighbours(QUERIES, ITEMS, k, metric, block_elements=7 * 150 * 5)
    np.testing.assert_array_equal(idx, np.argsort(full, axis=1)[:, :k])
    np.testing.assert_allclose(dist, np.sort(full, axis=1)[:, :k], atol=1e-9)


def test_exact_neighbours_pad_past_the_end_and_exclude():
    idx, dist = exact_neighbours(QUERIES[:2], ITEMS[:2], k=3)
    assert (idx[:, 2] == -1).all() and np.isinf(dist[:, 2]).all()
    idx, _ = exact_neighbours(ITEMS[:5], ITEMS[:5], k=1, exclude=np.arange(5))
    assert (idx[:, 0] != np.arange(5)).all()


def test_annoy_returns_the_exact_nearest_neighbour_on_a_small_set():
    index = build_index(IDS, ITEMS, LABELS, n_trees=10, search_k=10 * len(ITEMS), seed=3)
    assignment, summary = compare_with_exact(index, QUERIES, ITEMS)
    assert summary["agreement"] == 1.0 and summary["same_item"] == 1.0
    exact = np.argmin(cdist(QUERIES, ITEMS), axis=1)
    np.testing.assert_array_equal(assignment.chunk_id, IDS[exact])
    np.testing.assert_array_equal(assignment.cluster, LABELS[exact])
    np.testing.assert_allclose(assignment.distance, cdist(QUERIES, ITEMS).min(axis=1), rtol=1e-5)


def test_noise_is_not_indexed():
    labels = LABELS.copy()
    labels[:50] = -1
    index = build_index(IDS, ITEMS, labels, n_trees=5, search_k=2000, seed=0)
    assert len(index) == 100 and set(index.chunk_ids) == set(IDS[50:])
    assert (index.assign(ITEMS[:50]).chunk_id != IDS[:50]).all()


def test_threshold_rejects_far_queries():
    index = build_index(IDS, ITEMS, LABELS, n_trees=5, search_k=2000, seed=0)
    index.threshold = 1.0
    near = ITEMS[:3] + 0.01
    far = ITEMS[:3] + 100.0
    a = index.assign(np.vstack([near, far]))
    assert a.accepted.tolist() == [True] * 3 + [False] * 3
    assert (a.cluster[3:] == REJECTED).all()
    np.testing.assert_array_equal(a.cluster[:3], LABELS[:3])
    assert (a.nearest_cluster[3:] >= 0).all()  # the vote is kept beside the rejection
    assert (a.distance[3:] > 1.0).all()


def test_k_nearest_majority_vote_and_its_tie_break():
    items = np.array([[0.0], [1.5], [2.0], [2.5]])
    labels = np.array([0, 1, 1, 1])
    index = build_index(["a", "b", "c", "d"], items, labels, n_trees=3, search_k=100, seed=0)
    query = np.array([[0.1]])
    assert index.assign(query, k=1).cluster.tolist() == [0]
    vote = index.assign(query, k=3)
    assert vote.cluster.tolist() == [1] and vote.chunk_id.tolist() == ["b"]
    np.testing.assert_allclose(vote.distance, [1.4], rtol=1e-6)
    assert index.assign(query, k=2).cluster.tolist() == [0]  # 1 vote each: the nearest wins


def test_leave_one_out_distances_and_threshold_rules():
    indexed = LABELS != 0
    loo = leave_one_out_distances(ITEMS, indexed, block_elements=1000)
    full = cdist(ITEMS, ITEMS[indexed])
    full[np.flatnonzero(indexed), np.arange(indexed.sum())] = np.inf
    np.testing.assert_allclose(loo, full.min(axis=1), atol=1e-9)
    value, info = threshold_from_rule("loo_percentile", loo, percentile=99.0)
    assert value == pytest.approx(np.percentile(loo, 99)) and info["rule"] == "loo_percentile"
    assert info["history_share_beyond"] == pytest.approx(0.01, abs=0.01)
    assert threshold_from_rule("fixed", loo, fixed_value=3.0)[0] == 3.0
    assert threshold_from_rule("none", loo)[0] is None
    with pytest.raises(ValueError, match="threshold rule"):
        threshold_from_rule("median", loo)


def test_empty_index_rejects_everything():
    index = build_index(IDS, ITEMS, np.full(150, -1), n_trees=2, search_k=10, seed=0)
    a, summary = compare_with_exact(index, QUERIES)
    assert len(index) == 0 and (a.cluster == REJECTED).all() and not a.accepted.any()
    assert summary["share_beyond_threshold"] == 1.0
    assert threshold_from_rule("loo_percentile", np.full(3, np.inf))[0] is None


def test_queries_of_the_wrong_size_are_refused():
    index = build_index(IDS, ITEMS, LABELS, n_trees=2, search_k=10, seed=0)
    with pytest.raises(ValueError, match="dimensions"):
        index.assign(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="metric"):
        build_index(IDS, ITEMS, LABELS, metric="hamming")
    assert index.assign(np.zeros((0, 5))).cluster.shape == (0,)


def test_same_seed_same_trees_same_answers():
    queries = RNG.normal(size=(30, 5))
    first, second = (
        build_index(IDS, ITEMS, LABELS, n_trees=3, search_k=5, seed=11).query(queries, 4)
        for _ in range(2)
    )
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
