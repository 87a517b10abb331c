"""Cluster report: counts, silhouette, ARI and purity beside a same-size random relabelling."""

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.clustering import (
    NO_GROUND_TRUTH,
    cluster_summary,
    ground_truth_report,
    ground_truth_scores,
    purity,
    silhouette_non_noise,
)


def test_cluster_summary_counts_noise_and_sizes():
    summary = cluster_summary(np.array([0, 0, 1, -1, 1, 1, -1, 2]))
    assert summary["n_clusters"] == 3 and summary["n_noise"] == 2
    assert summary["noise_fraction"] == 0.25
    assert summary["cluster_sizes"] == {"0": 2, "1": 3, "2": 1}
    assert (summary["size_min"], summary["size_median"], summary["size_max"]) == (1, 2.0, 3)
    assert cluster_summary(np.array([-1, -1]))["n_clusters"] == 0


def test_silhouette_on_non_noise_points_only():
    rng = np.random.default_rng(0)
    vectors = np.vstack(
        [rng.normal(0, 0.1, (20, 2)), rng.normal(5, 0.1, (20, 2)), rng.uniform(-50, 50, (5, 2))]
    )
    labels = np.r_[np.zeros(20), np.ones(20), -np.ones(5)].astype(int)
    result = silhouette_non_noise(vectors, labels)
    assert result["silhouette"] > 0.9 and result["silhouette_points"] == 40
    assert silhouette_non_noise(vectors, labels, max_points=10)["silhouette_points"] == 10
    single = silhouette_non_noise(vectors, np.where(labels == 1, 0, labels))
    assert single["silhouette"] is None and "undefined" in single["silhouette_note"]


def test_ari_and_purity_beside_their_random_baseline():
    truth = np.repeat(np.array(["cross", "wait", "walk"], dtype=object), 30)
    perfect = np.repeat([4, 7, 9], 30)
    scores = ground_truth_scores(perfect, truth, n_random=20, seed=1)
    assert scores["ari"] == 1.0 and scores["purity"] == 1.0
    assert abs(scores["ari_random_mean"]) < 0.05
    assert scores["purity_random_mean"] < 0.6
    assert ground_truth_scores(perfect, truth, 20, 1) == scores  # seeded
    noisy = perfect.copy()
    noisy[:30] = -1  # noise is left out of both scores
    assert ground_truth_scores(noisy, truth, 5, 0)["n_points"] == 60
    assert purity(np.array([0, 0, 1, 1]), np.array(["a", "b", "b", "b"])) == 0.75


def test_ground_truth_joined_on_chunk_id_or_reported_missing():
    ids = np.array(["a#0", "a#1", "b#0", "b#1"])
    labels = np.array([0, 0, 1, 1])
    truth = pd.DataFrame(
        {
            "chunk_id": ["a#0", "a#1", "b#0", "z#9"],
            "phase": ["walk", "walk", "wait", "wait"],
            "oracle_label": ["not_cross"] * 4,
        }
    )
    report = ground_truth_report(
        ids, labels, truth, ["phase", "oracle_label", "absent"], n_random=3, seed=0
    )
    assert report["available"] and report["chunks_with_truth"] == 3
    assert report["phase"]["ari"] == pytest.approx(1.0) and report["oracle_label"]["purity"] == 1.0
    assert "no column" in report["absent"]["note"]
    empty = ground_truth_report(ids, labels, truth.iloc[:0], ["phase"])
    assert empty == {"available": False, "note": NO_GROUND_TRUTH}
