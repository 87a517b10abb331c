"""The one fit recipe of a cluster space: standardiser (raw space) → HDBSCAN on the history →
Annoy index over the non-noise chunks → the space's leave-one-out distance threshold.

Called by the cluster stage (on train + validation) and by the cross-validation path (on each
fold's history bank), so both fit a space the same way (docs/clusters.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ped_pipeline.trajectories import FEATURES, Standardiser, chunk_tensor

from .features import raw_vectors, space_vectors
from .fit import NOISE, fit_hdbscan
from .index import ClusterIndex, build_index, leave_one_out_distances, threshold_from_rule
from .settings import ClusterSettings


@dataclass
class ClusterSpace:
    """A fitted space: the history ``chunk_ids``, ``standardiser`` (None: vectors used as given),
    HDBSCAN ``labels`` of the history rows (noise −1), the ``index`` (non-noise rows) with its
    threshold, and the (scaled) history ``vectors`` the clusters were fitted on."""

    chunk_ids: np.ndarray
    standardiser: Standardiser | None
    labels: np.ndarray
    index: ClusterIndex
    vectors: np.ndarray


def fit_cluster_space(
    chunk_ids: np.ndarray,
    vectors: np.ndarray,
    params: ClusterSettings | Mapping[str, Any],
    *,
    standardise: Sequence[str] | None = None,
) -> ClusterSpace:
    """Fit a space on the history ``vectors`` (N, d) of ``chunk_ids`` with the ``cluster``
    settings or parameters (:class:`ClusterSettings`: hdbscan, annoy, threshold, k_nearest, seed).

    ``standardise``: column names to fit a :class:`Standardiser` on the vectors first (the raw
    space); None: the vectors are the space (embeddings, or raw units). Raises ``ValueError``
    when HDBSCAN cannot run (too few chunks for ``min_samples``).
    """
    settings = ClusterSettings.from_params(params)
    annoy, threshold = settings.annoy, settings.threshold
    vectors = np.asarray(vectors, dtype=np.float64)
    standardiser = None if standardise is None else Standardiser.fit(vectors, standardise)
    if standardiser is not None:
        vectors = standardiser.transform(vectors)
    labels = fit_hdbscan(vectors, settings.hdbscan)
    index = build_index(
        chunk_ids,
        vectors,
        labels,
        n_trees=annoy.n_trees,
        search_k=annoy.search_k,
        metric=annoy.metric,
        seed=settings.seed,
        n_jobs=annoy.n_jobs,
        k_nearest=settings.k_nearest,
    )
    loo = leave_one_out_distances(vectors, labels != NOISE, index.metric, annoy.block_elements)
    index.threshold, index.threshold_info = threshold_from_rule(
        threshold.rule, loo, threshold.percentile, threshold.fixed_value
    )
    return ClusterSpace(np.asarray(chunk_ids), standardiser, labels, index, vectors)


def fit_raw_space(
    chunks: pd.DataFrame, history: pd.DataFrame, params: Mapping[str, Any]
) -> tuple[pd.DataFrame, ClusterSpace]:
    """The cluster stage's raw space: every chunk's ``raw_vectors``, the space fitted on the rows
    of ``history`` with ``in_history`` (standardised with their statistics only).

    Returns the ``raw_features`` table (chunk_id + one standardised column per feature, every
    chunk, in ``history``'s order) and the fitted space.
    """
    ids, values, padding = chunk_tensor(chunks)
    means = pd.DataFrame(raw_vectors(values, padding), index=ids, columns=list(FEATURES))
    means = means.reindex(history["chunk_id"].to_numpy()).to_numpy()
    in_history = history["in_history"].to_numpy(dtype=bool)
    space = fit_cluster_space(
        history["chunk_id"].to_numpy()[in_history],
        means[in_history],
        params,
        standardise=FEATURES,
    )
    table = pd.DataFrame(space.standardiser.transform(means), columns=list(FEATURES))
    table.insert(0, "chunk_id", history["chunk_id"].to_numpy())
    return table, space


def fit_table_space(
    table: pd.DataFrame, history: pd.DataFrame, params: Mapping[str, Any], name: str
) -> ClusterSpace:
    """A space of a vector table (``embeddings``: chunk_id + e0..), fitted on its history rows."""
    ids = history.loc[history["in_history"], "chunk_id"].to_numpy()
    return fit_cluster_space(ids, space_vectors(table, ids, name), params)
