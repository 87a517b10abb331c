"""Nodes of the method_resources pipeline: the run's settings parsed once, with the history bank,
the cluster products and the chunks' context, into one ``MethodResources``."""

from __future__ import annotations

from dataclasses import replace

import pandas as pd

from ped_pipeline.clustering import ClusterIndex
from ped_pipeline.evaluation.method_table import ClusterProducts, MethodResources
from ped_pipeline.evaluation.settings import EvaluationSettings
from ped_pipeline.selection.settings import ReachabilitySettings, with_dt


def assemble_method_resources(  # noqa: PLR0913, PLR0917 (a Kedro node: one argument per input)
    reachability_instances: pd.DataFrame,
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    chunk_labels: pd.DataFrame,
    embeddings: pd.DataFrame,
    raw_feature_standardiser: dict,
    raw_cluster_index: ClusterIndex,
    transformer_cluster_index: ClusterIndex,
    reachability: dict,
    cluster: dict,
    train: dict,
    evaluation: dict,
    dt: float,
) -> MethodResources:
    """The ``reachability`` and ``evaluation`` settings (parsed here, once per run; ``dt``, the
    data's sample period, is reachability's ``options.dt``), the history bank and the cluster
    products (docs/evaluation.md); ``chunk_context`` is added by :func:`add_chunk_context`."""
    evaluation_settings = EvaluationSettings.from_params(evaluation)
    return MethodResources(
        settings=ReachabilitySettings.from_params(with_dt(reachability, dt)),
        evaluation=evaluation_settings,
        instances=reachability_instances,
        chunks=chunks,
        track_split=track_split,
        chunk_labels=chunk_labels,
        products=ClusterProducts(
            embeddings,
            raw_feature_standardiser,
            raw_cluster_index,
            transformer_cluster_index,
            cluster,
            train,
            evaluation_settings,
        ),
    )


def add_chunk_context(
    method_resources: MethodResources, chunk_context: pd.DataFrame
) -> MethodResources:
    """``method_resources`` with every chunk's context at its t₀ (``chunk_context``, for
    ``context_clusters``; a node of its own, so no node takes more than eight data inputs)."""
    products = replace(method_resources.products, chunk_context=chunk_context)
    return replace(method_resources, products=products)
