"""The method table of a run, from the stage products and parameters: the built-in selectors and
the cluster methods served by the cluster stage's indexes and the embeddings (no CV) or by spaces
fitted per fold (CV; the one encoder reused unless ``evaluation.cv.retrain_encoder``), and
``context_clusters`` with the run's ``chunk_context``."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import pandas as pd

from ped_pipeline.clustering import ClusterIndex
from ped_pipeline.selection.clusters import cluster_resources
from ped_pipeline.selection.context import Method
from ped_pipeline.selection.context_clusters import context_resources
from ped_pipeline.selection.engine import plan_folds
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.settings import (
    CONTEXT,
    RAW,
    TRANSFORMER,
    ReachabilitySettings,
    SelectionSettings,
)

from .fold_encoder import EncoderTraining, FoldEncoder
from .settings import EvaluationSettings

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClusterProducts:
    """What the cluster methods need from the earlier stages: ``embeddings``, the cluster stage's
    ``raw_feature_standardiser`` and indexes, and the ``cluster`` / ``train`` parameters (to fit
    spaces and encoders per fold), with the evaluation's settings; ``chunk_context`` (each
    chunk's context at its t₀, for ``context_clusters``; None: every context unknown)."""

    embeddings: pd.DataFrame | None
    raw_feature_standardiser: Mapping[str, Any] | None
    raw_cluster_index: ClusterIndex | None
    transformer_cluster_index: ClusterIndex | None
    cluster_params: Mapping[str, Any]
    train_params: Mapping[str, Any]
    evaluation: EvaluationSettings
    chunk_context: pd.DataFrame | None = None


def method_table(
    settings: SelectionSettings,
    instances: pd.DataFrame,
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    products: ClusterProducts,
) -> dict[str, Method]:
    """Every method for an evaluation with ``settings`` (its folds decide stage vs. refit).

    Without a cluster method in ``settings.methods`` the cluster products are not read at all.
    """
    if not set(settings.methods) & {RAW, TRANSFORMER, CONTEXT}:
        return methods()
    fold_history, fold_embeddings = {}, None
    if products.evaluation.retrain_encoder and settings.cv_folds is not None:
        _, plan = plan_folds(instances, track_split, settings)
        fold_history = {fold: history for fold, (history, _) in plan.items()}
        training = EncoderTraining.from_tables(chunks, track_split, products.train_params)
        fold_embeddings = FoldEncoder(training)
    resources = cluster_resources(
        method_params=products.evaluation.cluster_methods,
        cluster_params=products.cluster_params,
        embeddings=products.embeddings,
        raw_standardiser=products.raw_feature_standardiser,
        raw_index=products.raw_cluster_index,
        transformer_index=products.transformer_cluster_index,
        track_split=track_split,
        cv_folds=settings.cv_folds,
        fold_history=fold_history,
        fold_embeddings=fold_embeddings,
    )
    logger.info("cluster methods: encoder %s", resources.encoder_mode)
    context = context_resources(
        resources, products.evaluation.context_clusters, products.chunk_context
    )
    return methods(resources, context)


@dataclass(frozen=True)
class MethodResources:
    """Everything the methods of a run need, assembled once (the ``method_resources`` node) and
    passed as one input: the parsed ``reachability`` and ``evaluation`` settings, the history bank
    (``chunks``, ``track_split``, the oracle's ``chunk_labels``, the ``instances``) and the
    cluster products. Held in memory only (its Annoy indexes cannot be copied)."""

    settings: ReachabilitySettings
    evaluation: EvaluationSettings
    instances: pd.DataFrame
    chunks: pd.DataFrame
    track_split: pd.DataFrame
    chunk_labels: pd.DataFrame
    products: ClusterProducts

    def method_table(
        self, settings: SelectionSettings | None = None, *, stage_indexes: bool = True
    ) -> dict[str, Method]:
        """:func:`method_table` for ``settings`` (default: the run's); ``stage_indexes=False``
        leaves the cluster stage's indexes out, so the spaces are fitted on each fold's history."""
        products = self.products
        if not stage_indexes:
            products = replace(
                products,
                raw_feature_standardiser=None,
                raw_cluster_index=None,
                transformer_cluster_index=None,
            )
        return method_table(
            settings or self.settings, self.instances, self.chunks, self.track_split, products
        )
