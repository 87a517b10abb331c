"""Nodes of the reachability pipeline: thin adapters of ``ped_pipeline.selection``."""

from __future__ import annotations

import logging
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from ped_pipeline.clustering import ClusterIndex
from ped_pipeline.evaluation.calibration import CalibrationSettings
from ped_pipeline.evaluation.calibration_report import (
    calibration_report,
    equal_coverage_markdown,
    equal_coverage_table,
)
from ped_pipeline.evaluation.method_table import ClusterProducts, method_table
from ped_pipeline.evaluation.settings import EvaluationSettings
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.oracle import label_chunks
from ped_pipeline.selection.regions import intersection_regions, validate_regions
from ped_pipeline.selection.settings import ReachabilityConfig
from ped_pipeline.selection.summary import reachability_report, summary_steps

logger = logging.getLogger(__name__)


def build_intersection_regions(
    intersections: dict | None, raw_dir: str, parameters: dict, demo_regions: dict | None = None
) -> dict:
    """``intersections`` parameter (and, in the ``demo`` pipeline, the demo's regions) →
    {intersection: regions FeatureCollection}.

    Map paths are relative to ``raw_dir``, regions files to the project root (the working
    directory of ``kedro run``). The demo's regions come through the catalog (so the demo is
    generated first) under the name in their properties, unless the parameter names that
    intersection. Intersections without regions are left out (labeling unavailable).
    """
    regions = ReachabilityConfig.from_params(parameters).regions
    demo = {} if demo_regions is None else validate_regions(demo_regions, "demo_regions")
    configured = intersection_regions(
        intersections,
        raw_dir,
        Path.cwd(),
        sidewalk_width=regions.sidewalk_width,
        crosswalk_margin=regions.crosswalk_margin,
    )
    return ({demo["properties"]["name"]: demo} if demo else {}) | configured


def label_history_chunks(chunks: pd.DataFrame, intersection_regions: dict) -> pd.DataFrame:
    """Oracle label of every chunk (chunk_id, intersection, label); ``unavailable`` without regions."""
    labels = label_chunks(chunks, intersection_regions)
    logger.info("oracle labels: %s", labels["label"].value_counts().to_dict())
    return labels


def build_reachability_instances(tracks: pd.DataFrame, parameters: dict) -> pd.DataFrame:
    """Instances of every track (docs/method.md §8); the evaluation picks test and calibration ones."""
    steps = ReachabilityConfig.from_params(parameters).selection.steps
    instances = build_instances(tracks, None, horizon=steps)
    logger.info("instances: %d over %d tracks", len(instances), instances["track_id"].nunique())
    return instances


def _run_methods(  # noqa: PLR0913, PLR0917
    instances: pd.DataFrame,
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    chunk_labels: pd.DataFrame,
    config: ReachabilityConfig,
    products: ClusterProducts,
    calibration: bool = False,
) -> pd.DataFrame:
    """The engine over the method table of ``products`` (both sets nodes below)."""
    return run_methods(
        instances,
        chunks,
        track_split,
        chunk_labels,
        settings=config.selection,
        options=config.options,
        methods=method_table(config.selection, instances, chunks, track_split, products),
        calibration=calibration,
    )


def compute_reachable_sets(  # noqa: PLR0913, PLR0917 (a Kedro node: one argument per input)
    reachability_instances: pd.DataFrame,
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    chunk_labels: pd.DataFrame,
    parameters: dict,
    embeddings: pd.DataFrame,
    raw_feature_standardiser: dict,
    raw_cluster_index: ClusterIndex,
    transformer_cluster_index: ClusterIndex,
    cluster_parameters: dict,
    train_parameters: dict,
    evaluation_parameters: dict,
) -> pd.DataFrame:
    """One row per evaluated instance × method (``reachability.methods``), with fallbacks; the
    cluster methods served by the cluster stage's products or by spaces fitted per fold.

    Per-step lists (``area_per_step``, ``inclusion_per_step``, ``gauge_per_step``: index k−1 ↔
    step k = 1…48; a fallback row carries the lists of the set it delivered).
    """
    config = ReachabilityConfig.from_params(parameters)
    products = ClusterProducts(
        embeddings,
        raw_feature_standardiser,
        raw_cluster_index,
        transformer_cluster_index,
        cluster_parameters,
        train_parameters,
        EvaluationSettings.from_params(evaluation_parameters),
    )
    return _run_methods(reachability_instances, chunks, track_split, chunk_labels, config, products)


def compute_calibration_sets(  # noqa: PLR0913, PLR0917 (a Kedro node: one argument per input)
    reachability_instances: pd.DataFrame,
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    chunk_labels: pd.DataFrame,
    parameters: dict,
    embeddings: pd.DataFrame,
    cluster_parameters: dict,
    train_parameters: dict,
    evaluation_parameters: dict,
) -> pd.DataFrame:
    """Without ``cv_folds``: the sets of split conformal calibration (docs/calibration.md), the
    validation and test tracks' instances × method predicted with train-only history
    (``engine.calibration_plan``), ``reachable_sets`` columns plus ``split`` (validation: the
    calibration set, test: the calibrated one). The cluster spaces are fitted on that history
    (no stage index is passed, so ``prepare_space`` fits them per fold as in CV). With
    ``cv_folds`` an empty table: the out-of-fold ``reachable_sets`` are calibrated."""
    config = ReachabilityConfig.from_params(parameters)
    if config.selection.cv_folds is not None:
        return pd.DataFrame({"instance_id": pd.Series(dtype=str), "split": pd.Series(dtype=str)})
    products = ClusterProducts(
        embeddings,
        None,
        None,
        None,
        cluster_parameters,
        train_parameters,
        EvaluationSettings.from_params(evaluation_parameters),
    )
    rows = _run_methods(
        reachability_instances, chunks, track_split, chunk_labels, config, products, True
    )
    split = track_split.set_index("track_id")["split"]
    return rows.assign(split=rows["track_id"].map(split).to_numpy(dtype=object))


def summarise_reachable_sets(
    reachable_sets: pd.DataFrame, parameters: dict
) -> tuple[dict, pd.DataFrame, str, dict]:
    """Summary per method as JSON, CSV table, Markdown and MLflow metrics
    (``selection.summary.reachability_report``)."""
    config = ReachabilityConfig.from_params(parameters)
    report, table, markdown, metrics = reachability_report(
        reachable_sets, config.selection, config.options.dt
    )
    logger.info("reachability summary:\n%s", markdown)
    return report, table, markdown, metrics


def calibrate_methods(
    reachable_sets: pd.DataFrame,
    calibration_sets: pd.DataFrame,
    calibration_parameters: dict,
    parameters: dict,
    evaluation_parameters: dict,
) -> tuple[pd.DataFrame, pd.DataFrame, str, dict, Figure]:
    """Calibration of every method (docs/calibration.md): the λ table, the summary as CSV and
    Markdown, MLflow metrics and the coverage-area figure at 4.8 s. With ``cv_folds``
    cross-conformal over the folds of ``reachable_sets``; without, split conformal on
    ``calibration_sets`` (λ from the validation tracks, applied to the test tracks)."""
    config = ReachabilityConfig.from_params(parameters)
    notes = []
    retrain = EvaluationSettings.from_params(evaluation_parameters).retrain_encoder
    if "transformer_clusters" in config.selection.methods and not retrain:
        notes.append(
            "`evaluation.cv.retrain_encoder` is false: transformer_clusters' coverage is not "
            "guaranteed (the encoder saw some evaluated tracks)."
        )
    report = calibration_report(
        reachable_sets,
        CalibrationSettings.from_params(calibration_parameters),
        cross_validated=config.selection.cv_folds is not None,
        report_steps=summary_steps(config.options.dt),
        calibration_sets=calibration_sets,
        notes=notes,
        dt=config.options.dt,
    )
    logger.info("calibration summary:\n%s", report.markdown)
    return report.lambdas, report.summary, report.markdown, report.metrics, report.figure


def equal_coverage_table_i(
    reachable_sets: pd.DataFrame,
    calibration_sets: pd.DataFrame,
    calibration: pd.DataFrame,
    calibration_parameters: dict,
) -> tuple[pd.DataFrame, str]:
    """Table I's mean and median rows with every method calibrated to ``calibration.table_level``
    (final sets), with each row's coverage; as CSV and Markdown. The calibrated sets: the
    out-of-fold ``reachable_sets`` (CV), or the test rows of ``calibration_sets`` (no CV: the
    sets the split conformal λ was made for)."""
    level = CalibrationSettings.from_params(calibration_parameters).table_level
    split = calibration_sets["split"] if "split" in calibration_sets.columns else None
    per_fold = split is None or not (split == "test").any()
    rows = reachable_sets if per_fold else calibration_sets[split == "test"]
    step = int(rows["area_per_step"].map(len).max()) if len(rows) else 48
    table = equal_coverage_table(rows, calibration, level, step, per_fold=per_fold)
    return table, equal_coverage_markdown(table, step)
