"""HDBSCAN on the history only: every history chunk labelled once, test chunks never fitted."""

import numpy as np
import pytest

from ped_pipeline.clustering import NOISE, NOT_FITTED, fit_hdbscan, fit_history

PARAMS = {
    "min_cluster_size": 5,
    "min_samples": 10,
    "metric": "euclidean",
    "cluster_selection_method": "eom",
    "copy": True,
}


def _blobs(n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    truth = np.repeat(np.arange(3), n)
    return centres[truth] + rng.normal(scale=0.5, size=(3 * n, 2)), truth


def test_blobs_are_found_and_every_history_chunk_is_labelled_once():
    vectors, truth = _blobs()
    in_history = np.ones(len(vectors), bool)
    in_history[::10] = False  # every tenth chunk is a test chunk
    labels = fit_history(vectors, in_history, PARAMS)
    assert labels.shape == (len(vectors),)
    assert (labels[~in_history] == NOT_FITTED).all()
    assert (labels[in_history] >= NOISE).all()
    hist, tru = labels[in_history], truth[in_history]
    assert len(set(hist) - {NOISE}) == 3
    for cluster in set(hist) - {NOISE}:
        assert len(set(tru[hist == cluster])) == 1


def test_test_chunks_never_influence_the_fit():
    vectors, _ = _blobs()
    in_history = np.arange(len(vectors)) % 7 != 0
    moved = vectors.copy()
    moved[~in_history] = np.random.default_rng(1).normal(
        scale=50, size=(int((~in_history).sum()), 2)
    )
    np.testing.assert_array_equal(
        fit_history(vectors, in_history, PARAMS), fit_history(moved, in_history, PARAMS)
    )
    np.testing.assert_array_equal(
        fit_history(vectors, in_history, PARAMS)[in_history],
        fit_hdbscan(vectors[in_history], PARAMS),
    )


def test_too_little_history_is_a_clear_error():
    with pytest.raises(ValueError, match="more than min_samples=30"):
        fit_hdbscan(np.zeros((30, 2)), {"min_cluster_size": 5, "min_samples": 30})
