"""Each cluster's distance to a query: that of its nearest member (``nearest_member_distances``;
``ClusterMembers``, grouped once, for many queries)."""

import numpy as np
import pytest

from ped_pipeline.clustering import ClusterMembers, nearest_member_distances


def brute_force(query, items, clusters, metric):
    """Each cluster's nearest-member distance, written out: (clusters, distances), nearest first."""
    if metric == "manhattan":
        gap = np.abs(items - query).sum(axis=1)
    elif metric == "angular":  # Annoy's: the euclidean distance of unit vectors
        unit = items / np.linalg.norm(items, axis=1, keepdims=True)
        gap = np.linalg.norm(unit - query / np.linalg.norm(query), axis=1)
    else:
        gap = np.linalg.norm(items - query, axis=1)
    expected = sorted((gap[clusters == c].min(), c) for c in np.unique(clusters))
    return [c for _, c in expected], [d for d, _ in expected]


@pytest.mark.parametrize("metric", ["euclidean", "manhattan", "angular"])
def test_clusters_ordered_by_their_nearest_member(metric: str) -> None:
    rng = np.random.default_rng(0)
    items = rng.normal(size=(40, 3))
    clusters = rng.integers(0, 5, size=40) * 3  # ids need not be contiguous
    query = rng.normal(size=3)
    expected_ids, expected = brute_force(query, items, clusters, metric)
    ids, dist = nearest_member_distances(query, items, clusters, metric)
    assert ids.tolist() == expected_ids
    np.testing.assert_allclose(dist, expected, atol=1e-9)


def test_no_items_no_clusters() -> None:
    ids, dist = nearest_member_distances(np.zeros(2), np.zeros((0, 2)), np.zeros(0))
    assert len(ids) == 0 and len(dist) == 0


@pytest.mark.parametrize("metric", ["euclidean", "manhattan", "angular"])
def test_members_grouped_once_answer_every_query(metric: str) -> None:
    rng = np.random.default_rng(1)
    items, clusters = rng.normal(size=(60, 4)), rng.integers(0, 7, size=60)
    members = ClusterMembers.of(items, clusters, metric)
    for query in rng.normal(size=(10, 4)):  # one grouping, many queries: nothing carried over
        ids, dist = members.nearest(query)
        expected_ids, expected = brute_force(query, items, clusters, metric)
        assert ids.tolist() == expected_ids
        np.testing.assert_allclose(dist, expected, atol=1e-9)
    with pytest.raises(ValueError, match="query has 5 values, the items 4"):
        members.nearest(np.zeros(5))
