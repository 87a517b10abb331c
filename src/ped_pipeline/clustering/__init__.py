"""Behaviour clusters (no Kedro): raw-feature space, HDBSCAN on the history, the nearest-cluster
Annoy index with its distance threshold, reports and PCA figures (docs/method.md §3, docs/clusters.md).
"""

from ped_pipeline.clustering.features import (
    HISTORY_SPLITS,
    chunk_history,
    masked_time_mean,
    raw_vectors,
    space_vectors,
)
from ped_pipeline.clustering.figures import pca_3d, pca_figure
from ped_pipeline.clustering.fit import NOISE, NOT_FITTED, fit_hdbscan, fit_history
from ped_pipeline.clustering.index import (
    REJECTED,
    THRESHOLD_RULES,
    Assignment,
    ClusterIndex,
    ClusterMembers,
    assign_exact,
    build_index,
    compare_with_exact,
    exact_neighbours,
    leave_one_out_distances,
    nearest_member_distances,
    threshold_from_rule,
)
from ped_pipeline.clustering.report import (
    NO_GROUND_TRUTH,
    cluster_report,
    cluster_summary,
    ground_truth_report,
    ground_truth_scores,
    purity,
    silhouette_non_noise,
)
from ped_pipeline.clustering.settings import ClusterSettings
from ped_pipeline.clustering.space import (
    ClusterSpace,
    fit_cluster_space,
    fit_raw_space,
    fit_table_space,
)
from ped_pipeline.trajectories import Standardiser

__all__ = [
    "ClusterSettings",
    "ClusterSpace",
    "fit_cluster_space",
    "fit_raw_space",
    "fit_table_space",
    "HISTORY_SPLITS",
    "NOISE",
    "NOT_FITTED",
    "NO_GROUND_TRUTH",
    "REJECTED",
    "THRESHOLD_RULES",
    "Assignment",
    "ClusterIndex",
    "Standardiser",
    "assign_exact",
    "build_index",
    "chunk_history",
    "cluster_report",
    "cluster_summary",
    "compare_with_exact",
    "exact_neighbours",
    "ClusterMembers",
    "nearest_member_distances",
    "fit_hdbscan",
    "fit_history",
    "ground_truth_report",
    "ground_truth_scores",
    "leave_one_out_distances",
    "masked_time_mean",
    "pca_3d",
    "pca_figure",
    "purity",
    "raw_vectors",
    "silhouette_non_noise",
    "space_vectors",
    "threshold_from_rule",
]
