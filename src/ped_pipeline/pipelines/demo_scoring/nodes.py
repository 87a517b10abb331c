"""Nodes of the demo_scoring pipeline: thin adapters of ``ped_pipeline.clustering.report``."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from ped_pipeline.clustering import ground_truth_report
from ped_pipeline.clustering.settings import DemoScoringSettings

SPACES = ("raw", "transformer")
SCORES = ("ari", "ari_random_mean", "purity", "purity_random_mean")


def score_clusters(
    cluster_labels: pd.DataFrame,
    ground_truth: pd.DataFrame,
    parameters: dict[str, Any],
    seed: int,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """HDBSCAN's labels of the history chunks (``cluster_labels``) of each space against each
    ground-truth column → ``demo_cluster_scores`` (JSON) and its MLflow metrics.

    Per column: ARI and purity on the non-noise history chunks beside their means over
    ``n_random`` seeded random relabellings; metrics ``<space>.<column>_<score>``.
    """
    settings = DemoScoringSettings.from_params(parameters)
    history = cluster_labels[cluster_labels["in_history"]]
    report = {
        space: ground_truth_report(
            history["chunk_id"].to_numpy(),
            history[f"{space}_cluster"].to_numpy(),
            ground_truth,
            list(settings.ground_truth_columns),
            n_random=settings.n_random,
            seed=seed,
        )
        for space in SPACES
    }
    metrics = {
        f"{space}.{column}_{name}": {"value": float(scores[name]), "step": 0}
        for space, truth in report.items()
        for column, scores in truth.items()
        if isinstance(scores, dict)
        for name in SCORES
        if scores.get(name) is not None and np.isfinite(scores[name])
    }
    return report, metrics
