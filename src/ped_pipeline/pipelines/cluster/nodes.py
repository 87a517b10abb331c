"""cluster nodes: thin adapters from catalog tables to ``ped_pipeline.clustering``.

A *space table* is chunk_id + float vector columns (``raw_features``: x..ay; ``embeddings``:
e0..e127). ``chunk_history`` says which chunks are history (train + validation) and which test.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ped_pipeline.clustering import (
    NOISE,
    NOT_FITTED,
    ClusterIndex,
    ClusterSettings,
    ClusterSpace,
    chunk_history,
    cluster_report,
    cluster_summary,
    compare_with_exact,
    fit_raw_space,
    fit_table_space,
    pca_figure,
    silhouette_non_noise,
    space_vectors,
)
from ped_pipeline.clustering.settings import AnnoySettings, ClusterReportSettings

logger = logging.getLogger(__name__)


def make_chunk_history(
    chunks: pd.DataFrame, track_split: pd.DataFrame, history_splits: list[str]
) -> pd.DataFrame:
    """chunks + track_split → one row per chunk: chunk_id, track_id, split, in_history."""
    history = chunk_history(chunks, track_split, history_splits)
    logger.info(
        "cluster: %d history chunks, %d other chunks",
        history["in_history"].sum(),
        (~history["in_history"]).sum(),
    )
    return history


def fit_raw_cluster_space(
    chunks: pd.DataFrame, history: pd.DataFrame, parameters: dict[str, Any]
) -> tuple[pd.DataFrame, dict, pd.DataFrame, ClusterIndex]:
    """chunks → ``raw_features`` (standardised padding-masked time means), the standardiser
    (history mean and scale per feature, to standardise a new pedestrian the same way), the
    history chunks' clusters and the index (``clustering.fit_raw_space``)."""
    settings = ClusterSettings.from_params(parameters)
    table, space = fit_raw_space(chunks, history, settings)
    _log_space(space, settings)
    return table, space.standardiser.to_dict(), _labels(space), space.index


def fit_transformer_cluster_space(
    embeddings: pd.DataFrame, history: pd.DataFrame, parameters: dict[str, Any]
) -> tuple[pd.DataFrame, ClusterIndex]:
    """``embeddings`` → the history chunks' clusters and the index of the transformer space."""
    settings = ClusterSettings.from_params(parameters)
    space = fit_table_space(embeddings, history, settings, "history vectors")
    _log_space(space, settings)
    return _labels(space), space.index


def _labels(space: ClusterSpace) -> pd.DataFrame:
    return pd.DataFrame({"chunk_id": space.chunk_ids, "cluster": space.labels})


def _log_space(space: ClusterSpace, settings: ClusterSettings) -> None:
    labels = space.labels
    logger.info(
        "cluster: %d clusters, %.0f%% noise on %d history chunks",
        labels.max() + 1,
        100 * (labels == NOISE).mean(),
        len(labels),
    )
    logger.info(
        "cluster: index of %d chunks, threshold %s (%s)",
        len(space.index),
        space.index.threshold,
        settings.threshold.rule,
    )


def evaluate_index(
    index: ClusterIndex, space: pd.DataFrame, history: pd.DataFrame, annoy_params: dict[str, Any]
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Assign the test chunks with the index; compare Annoy's labels with the exact neighbour's.

    Returns the test assignments (chunk_id, assigned, nearest_cluster, distance, accepted,
    nearest_chunk_id; assigned −1 beyond the threshold) and the comparison summary.
    """
    test_ids = history.loc[~history["in_history"], "chunk_id"].to_numpy()
    queries = space_vectors(space, test_ids, "test vectors").reshape(len(test_ids), index.dimension)
    items = space_vectors(space, index.chunk_ids, "indexed vectors") if len(index) else None
    block = AnnoySettings.from_params(annoy_params).block_elements
    assignment, summary = compare_with_exact(index, queries, items, block)
    summary["threshold_info"] = index.threshold_info
    if "agreement" in summary:
        logger.info(
            "cluster: Annoy agrees with the exact neighbour on %.1f%% of %d test chunks, "
            "%.1f%% beyond the threshold",
            100 * summary["agreement"],
            len(test_ids),
            100 * summary["share_beyond_threshold"],
        )
    table = pd.DataFrame(
        {
            "chunk_id": test_ids,
            "assigned": assignment.cluster,
            "nearest_cluster": assignment.nearest_cluster,
            "distance": assignment.distance,
            "accepted": assignment.accepted,
            "nearest_chunk_id": assignment.chunk_id,
        }
    )
    return table, summary


def make_cluster_labels(
    history: pd.DataFrame,
    raw_labels: pd.DataFrame,
    transformer_labels: pd.DataFrame,
    raw_test: pd.DataFrame,
    transformer_test: pd.DataFrame,
) -> pd.DataFrame:
    """``cluster_labels``: one row per chunk.

    ``raw_cluster`` / ``transformer_cluster``: HDBSCAN's label for history chunks (noise −1), −2
    (not fitted) for test chunks. ``*_assigned`` / ``*_distance``: the index's cluster of a test
    chunk (−1 beyond the threshold) and its distance; −2 / NaN for history chunks.
    """
    table = history[["chunk_id", "track_id", "split", "in_history"]].copy()
    for space, fitted, test in (
        ("raw", raw_labels, raw_test),
        ("transformer", transformer_labels, transformer_test),
    ):
        labels = fitted.set_index("chunk_id")["cluster"].reindex(table["chunk_id"])
        table[f"{space}_cluster"] = labels.fillna(NOT_FITTED).astype(np.int64).to_numpy()
        query = test.set_index("chunk_id").reindex(table["chunk_id"])
        table[f"{space}_assigned"] = (
            query["assigned"].fillna(NOT_FITTED).astype(np.int64).to_numpy()
        )
        table[f"{space}_distance"] = query["distance"].astype(float).to_numpy()
    return table


def space_report(
    space: pd.DataFrame,
    history_labels: pd.DataFrame,
    *,
    index_summary: dict[str, Any],
    hdbscan_params: dict[str, Any],
    report_params: dict[str, Any],
    seed: int,
) -> dict[str, Any]:
    """Clusters, noise, sizes, silhouette (non-noise) and index check of one space (the demo's
    ground-truth scores: the demo_scoring pipeline)."""
    ids = history_labels["chunk_id"].to_numpy()
    labels = history_labels["cluster"].to_numpy()
    vectors = space_vectors(space, ids, "history vectors")
    return {
        "dimension": int(vectors.shape[1]),
        "clusters": cluster_summary(labels),
        **silhouette_non_noise(
            vectors,
            labels,
            hdbscan_params["metric"],
            ClusterReportSettings.from_params(report_params).silhouette_max_points,
            seed,
        ),
        "index": index_summary,
    }


def raw_pca_figure(space: pd.DataFrame, history_labels: pd.DataFrame, seed: int) -> Figure:
    """PCA (3 components) of the raw-feature history, coloured by cluster."""
    return _pca_figure(space, history_labels, "Raw features (6-d)", seed)


def transformer_pca_figure(space: pd.DataFrame, history_labels: pd.DataFrame, seed: int) -> Figure:
    """PCA (3 components) of the embedding history, coloured by cluster."""
    return _pca_figure(space, history_labels, "Transformer embeddings", seed)


def summarise_clusters(
    raw: dict[str, Any], transformer: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Both space reports → ``cluster_report`` (JSON) and ``cluster_metrics`` (MLflow metrics)."""
    return cluster_report({"raw": raw, "transformer": transformer})


def _pca_figure(space: pd.DataFrame, history_labels: pd.DataFrame, title: str, seed: int) -> Figure:
    ids = history_labels["chunk_id"].to_numpy()
    return pca_figure(
        space_vectors(space, ids, "history vectors"),
        history_labels["cluster"].to_numpy(),
        title,
        seed,
    )
