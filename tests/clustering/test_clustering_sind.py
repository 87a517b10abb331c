"""The raw space on the real SinD sample (the ``sind_in_process`` fixture), paper settings."""

from pathlib import Path

import pytest
import yaml
from kedro_datasets.matplotlib import MatplotlibDataset

from ped_pipeline.clustering import (
    NOISE,
    NOT_FITTED,
    REJECTED,
    build_index,
    chunk_history,
    compare_with_exact,
    fit_history,
    fit_raw_space,
    leave_one_out_distances,
    pca_figure,
    threshold_from_rule,
)
from ped_pipeline.trajectories import FEATURES

PARAMS = yaml.safe_load(
    (Path(__file__).resolve().parents[2] / "conf/base/parameters_cluster.yml").read_text()
)["cluster"]


@pytest.fixture(scope="module")
def sind_raw(sind_in_process):
    history = chunk_history(sind_in_process.chunks, sind_in_process.track_split)
    table, _ = fit_raw_space(sind_in_process.chunks, history, PARAMS)
    vectors = table[list(FEATURES)].to_numpy()
    in_history = history["in_history"].to_numpy()
    labels = fit_history(vectors, in_history, PARAMS["hdbscan"])
    return history, vectors, in_history, labels


def test_every_sind_history_chunk_is_labelled_once_and_test_never_fitted(sind_raw, sind_in_process):
    history, _, in_history, labels = sind_raw
    assert history["chunk_id"].is_unique
    assert len(history) == sind_in_process.chunks["chunk_id"].nunique()
    assert in_history.any() and (~in_history).any()
    assert (labels[in_history] >= NOISE).all() and (labels[~in_history] == NOT_FITTED).all()
    test_tracks = set(sind_in_process.track_split.query("split == 'test'")["track_id"])
    assert set(history.loc[~in_history, "track_id"]) == test_tracks & set(history["track_id"])
    assert (labels[in_history] >= 0).any(), "the paper's settings find no cluster on the sample"


def test_sind_index_agrees_with_exact_and_rejects_far_queries(sind_raw, tmp_path):
    history, vectors, in_history, labels = sind_raw
    hist = vectors[in_history]
    index = build_index(
        history.loc[in_history, "chunk_id"],
        hist,
        labels[in_history],
        n_trees=PARAMS["annoy"]["n_trees"],
        search_k=PARAMS["annoy"]["search_k"],
        seed=PARAMS["seed"],
    )
    loo = leave_one_out_distances(hist, labels[in_history] >= 0)
    index.threshold, _ = threshold_from_rule("loo_percentile", loo, 99.0)
    _, summary = compare_with_exact(index, vectors[~in_history], hist[labels[in_history] >= 0])
    assert summary["agreement"] >= 0.99
    far = index.assign(vectors[~in_history] + 100.0)
    assert (far.cluster == REJECTED).all()
    MatplotlibDataset(filepath=str(tmp_path / "raw_pca.png")).save(
        pca_figure(hist, labels[in_history], "SinD raw features")
    )
    assert (tmp_path / "raw_pca.png").stat().st_size > 10_000
