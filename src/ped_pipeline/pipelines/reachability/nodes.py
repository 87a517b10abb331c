"""Nodes of the reachability pipeline: thin adapters of ``ped_pipeline.selection``."""

from __future__ import annotations

import logging
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from ped_pipeline.constants import DT
from ped_pipeline.evaluation.adaptive import (
    DIFFICULTY_COLUMNS,
    difficulty_table,
    difficulty_tracks,
    fit_fold_difficulties,
    with_adaptive,
)
from ped_pipeline.evaluation.calibration import CalibrationSettings
from ped_pipeline.evaluation.calibration_report import (
    calibration_report,
    equal_coverage_markdown,
    equal_coverage_table,
)
from ped_pipeline.evaluation.centre_errors import centre_errors, centre_errors_markdown
from ped_pipeline.evaluation.context_coverage import context_calibration
from ped_pipeline.evaluation.displacement import (
    constant_velocity,
    displacement_errors,
    displacement_markdown,
    displacement_table,
)
from ped_pipeline.evaluation.method_table import MethodResources
from ped_pipeline.evaluation.place_calibration import calibration_by_place, place_markdown
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.instances import (
    CHUNK_LENGTH,
    build_instances,
    instance_arrays,
    observed_chunks,
)
from ped_pipeline.selection.oracle import label_chunks
from ped_pipeline.selection.physics import sets_velocity
from ped_pipeline.selection.regions import intersection_regions, validate_regions
from ped_pipeline.selection.settings import RegionSettings
from ped_pipeline.selection.summary import reachability_report, summary_steps

logger = logging.getLogger(__name__)


def build_intersection_regions(
    intersections: dict | None, raw_dir: str, regions: dict, demo_regions: dict | None = None
) -> dict:
    """``intersections`` parameter (and, in the ``demo`` pipeline, the demo's regions) →
    {intersection: regions FeatureCollection}, with ``reachability.regions``.

    Map paths are relative to ``raw_dir``, regions files to the project root (the working
    directory of ``kedro run``). The demo's regions come through the catalog (so the demo is
    generated first) under the name in their properties, unless the parameter names that
    intersection. Intersections without regions are left out (labeling unavailable).
    """
    settings = RegionSettings.from_params(regions)
    demo = {} if demo_regions is None else validate_regions(demo_regions, "demo_regions")
    configured = intersection_regions(
        intersections,
        raw_dir,
        Path.cwd(),
        sidewalk_width=settings.sidewalk_width,
        crosswalk_margin=settings.crosswalk_margin,
    )
    return ({demo["properties"]["name"]: demo} if demo else {}) | configured


def label_history_chunks(chunks: pd.DataFrame, intersection_regions: dict) -> pd.DataFrame:
    """Oracle label of every chunk (chunk_id, intersection, label); ``unavailable`` without regions."""
    labels = label_chunks(chunks, intersection_regions)
    logger.info("oracle labels: %s", labels["label"].value_counts().to_dict())
    return labels


def build_reachability_instances(
    tracks: pd.DataFrame, steps: int, chunk_length: int = CHUNK_LENGTH
) -> pd.DataFrame:
    """Instances of every track (docs/method.md §8); the evaluation picks test and calibration ones.
    ``steps``: ``reachability.steps``, ``chunk_length``: ``chunking.chunk_length``, the observed
    window (both checked before the run by the parameter schema)."""
    instances = build_instances(tracks, None, chunk_length=chunk_length, horizon=steps)
    logger.info("instances: %d over %d tracks", len(instances), instances["track_id"].nunique())
    return instances


def _run_methods(
    resources: MethodResources, *, calibration: bool = False, stage_indexes: bool = True
) -> pd.DataFrame:
    """The engine over the method table of ``resources`` (both sets nodes below)."""
    return run_methods(
        resources.instances,
        resources.chunks,
        resources.track_split,
        resources.chunk_labels,
        settings=resources.settings,
        options=resources.settings.options,
        methods=resources.method_table(stage_indexes=stage_indexes),
        calibration=calibration,
    )


def compute_reachable_sets(method_resources: MethodResources) -> pd.DataFrame:
    """One row per evaluated instance × method (``reachability.methods``), with fallbacks; the
    cluster methods served by the cluster stage's products or by spaces fitted per fold.

    Per-step lists (``area_per_step``, ``inclusion_per_step``, ``gauge_per_step``: index k−1 ↔
    step k = 1…48; a fallback row carries the lists of the set it delivered).
    """
    return _run_methods(method_resources)


def compute_calibration_sets(method_resources: MethodResources) -> pd.DataFrame:
    """Without ``cv_folds``: the sets of split conformal calibration (docs/calibration.md), the
    validation and test tracks' instances × method predicted with train-only history
    (``engine.calibration_plan``), ``reachable_sets`` columns plus ``split`` (validation: the
    calibration set, test: the calibrated one). The cluster spaces are fitted on that history
    (the stage's indexes are left out, so ``prepare_space`` fits them per fold as in CV). With
    ``cv_folds`` an empty table: the out-of-fold ``reachable_sets`` are calibrated."""
    if method_resources.settings.cv_folds is not None:
        return pd.DataFrame({"instance_id": pd.Series(dtype=str), "split": pd.Series(dtype=str)})
    rows = _run_methods(method_resources, calibration=True, stage_indexes=False)
    split = method_resources.track_split.set_index("track_id")["split"]
    return rows.assign(split=rows["track_id"].map(split).to_numpy(dtype=object))


def summarise_reachable_sets(
    reachable_sets: pd.DataFrame, method_resources: MethodResources
) -> tuple[dict, pd.DataFrame, str, dict]:
    """Summary per method as JSON, CSV table, Markdown and MLflow metrics
    (``selection.summary.reachability_report``)."""
    settings = method_resources.settings
    report, table, markdown, metrics = reachability_report(
        reachable_sets, settings, settings.options.dt
    )
    logger.info("reachability summary:\n%s", markdown)
    return report, table, markdown, metrics


def fit_calibration_difficulty(
    reachable_sets: pd.DataFrame,
    calibration_sets: pd.DataFrame,
    chunk_context: pd.DataFrame,
    calibration_parameters: dict,
    method_resources: MethodResources,
) -> tuple[dict, pd.DataFrame]:
    """With ``calibration.adaptive.enabled``: the difficulty models by fold label, each fitted on its
    train tracks only (``evaluation.adaptive.difficulty_tracks``), and every calibrated instance's
    d_k(x) under its fold's model: the out-of-fold ``reachable_sets`` (CV) or the validation and
    test rows of ``calibration_sets`` (no CV). Disabled: ``{}`` and an empty table."""
    adaptive = CalibrationSettings.from_params(calibration_parameters).adaptive
    if not adaptive.enabled:
        return {}, pd.DataFrame({c: pd.Series(dtype=object) for c in DIFFICULTY_COLUMNS})
    resources = method_resources
    dt = resources.settings.options.dt
    per_fold = resources.settings.cv_folds is not None
    rows = reachable_sets if per_fold else calibration_sets
    tracks = difficulty_tracks(resources.instances, resources.track_split, resources.settings)
    models = fit_fold_difficulties(
        resources.instances, resources.chunks, chunk_context, tracks, settings=adaptive, dt=dt
    )
    for label, model in models.items():
        logger.info(
            "difficulty model %s: fitted on %d train tracks, quantile %g, exponent %g "
            "(inner selection, area ÷ plain: %s)",
            label,
            len(model.tracks),
            model.quantile,
            model.exponent,
            model.selection["objective"].round(3).tolist(),
        )
    table = difficulty_table(
        models, rows, resources.instances, resources.chunks, chunk_context, dt=dt, per_fold=per_fold
    )
    return models, table


def calibrate_methods(
    reachable_sets: pd.DataFrame,
    calibration_sets: pd.DataFrame,
    calibration_parameters: dict,
    method_resources: MethodResources,
    calibration_difficulty: pd.DataFrame | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, str, dict, Figure]:
    """Calibration of every method (docs/calibration.md): the λ table, the summary as CSV and
    Markdown, MLflow metrics and the coverage-area figure at 4.8 s. With ``cv_folds``
    cross-conformal over the folds of ``reachable_sets``; without, split conformal on
    ``calibration_sets`` (λ from the validation tracks, applied to the test tracks). With
    ``calibration_difficulty`` rows (``calibration.adaptive.enabled``) every method also as
    ``<method>_adaptive``, its gauges divided by the instance's difficulty."""
    settings = method_resources.settings
    if calibration_difficulty is not None and not calibration_difficulty.empty:
        if settings.cv_folds is None:  # split conformal reads calibration_sets only
            calibration_sets = with_adaptive(calibration_sets, calibration_difficulty)
        else:
            reachable_sets = with_adaptive(reachable_sets, calibration_difficulty)
    notes = []
    if (
        "transformer_clusters" in settings.methods
        and not method_resources.evaluation.retrain_encoder
    ):
        notes.append(
            "`evaluation.cv.retrain_encoder` is false: transformer_clusters' coverage is not "
            "guaranteed (the encoder saw some evaluated tracks)."
        )
    report = calibration_report(
        reachable_sets,
        CalibrationSettings.from_params(calibration_parameters),
        cross_validated=settings.cv_folds is not None,
        report_steps=summary_steps(settings.options.dt),
        calibration_sets=calibration_sets,
        notes=notes,
        dt=settings.options.dt,
    )
    logger.info("calibration summary:\n%s", report.markdown)
    return report.lambdas, report.summary, report.markdown, report.metrics, report.figure


def _calibrated_rows(
    reachable_sets: pd.DataFrame, calibration_sets: pd.DataFrame
) -> tuple[pd.DataFrame, bool]:
    """The rows the run's λ were made for, and whether each takes its fold's λ: the out-of-fold
    ``reachable_sets`` (CV), or the test rows of ``calibration_sets`` (no CV, split conformal)."""
    split = calibration_sets["split"] if "split" in calibration_sets.columns else None
    per_fold = split is None or not (split == "test").any()
    return (reachable_sets if per_fold else calibration_sets[split == "test"]), per_fold


def equal_coverage_table_i(
    reachable_sets: pd.DataFrame,
    calibration_sets: pd.DataFrame,
    calibration: pd.DataFrame,
    calibration_parameters: dict,
    dt: float = DT,
) -> tuple[pd.DataFrame, str]:
    """Table I's mean and median rows with every method calibrated to ``calibration.table_level``
    (final sets), with each row's coverage; as CSV and Markdown. The calibrated sets: the
    out-of-fold ``reachable_sets`` (CV), or the test rows of ``calibration_sets`` (no CV: the
    sets the split conformal λ was made for). ``dt``: the sample period, for the title's time."""
    level = CalibrationSettings.from_params(calibration_parameters).table_level
    rows, per_fold = _calibrated_rows(reachable_sets, calibration_sets)
    step = int(rows["area_per_step"].map(len).max()) if len(rows) else 48
    table = equal_coverage_table(rows, calibration, level, step, per_fold=per_fold)
    return table, equal_coverage_markdown(table, step, dt)


def calibration_per_place(
    reachable_sets: pd.DataFrame,
    calibration_sets: pd.DataFrame,
    calibration: pd.DataFrame,
    calibration_parameters: dict,
) -> tuple[pd.DataFrame, str]:
    """Every method's calibrated coverage (with its interval over the place's tracks, λ fixed)
    and mean area per place (intersection or scene) at each ``calibration.levels``, final step;
    the rows as :func:`equal_coverage_table_i` takes them (docs/ethucy.md)."""
    settings = CalibrationSettings.from_params(calibration_parameters)
    rows, per_fold = _calibrated_rows(reachable_sets, calibration_sets)
    step = int(rows["area_per_step"].map(len).max()) if len(rows) else 48
    table = calibration_by_place(
        rows,
        calibration,
        settings.levels,
        step,
        per_fold=per_fold,
        resamples=settings.resamples,
        interval=settings.interval,
        seed=settings.seed,
    )
    markdown = place_markdown(table)
    logger.info("calibration per place:\n%s", markdown)
    return table, markdown


def calibration_per_context(
    reachable_sets: pd.DataFrame,
    calibration_sets: pd.DataFrame,
    chunk_context: pd.DataFrame,
    calibration_parameters: dict,
) -> tuple[pd.DataFrame, pd.DataFrame, str, dict]:
    """Every method's calibrated coverage per context group (``calibration.groups``) at each
    level, final step, pooled and with ``calibration.mondrian`` Mondrian: the table, the Mondrian
    λ, Markdown and MLflow metrics (docs/calibration.md, "Coverage per context group")."""
    rows, per_fold = _calibrated_rows(reachable_sets, calibration_sets)
    validation = None
    if not per_fold:
        validation = calibration_sets[calibration_sets["split"] == "validation"]
    result = context_calibration(
        rows,
        chunk_context,
        CalibrationSettings.from_params(calibration_parameters),
        per_fold=per_fold,
        calibration_sets=validation,
    )
    logger.info("calibration per context group:\n%s", result.markdown)
    return result.table, result.lambdas, result.markdown, result.metrics


def constant_velocity_errors(
    reachable_sets: pd.DataFrame, method_resources: MethodResources
) -> tuple[pd.DataFrame, str]:
    """ADE / FDE per place of the constant-velocity forecast from p₀ with the physics bound's v₀
    (``reachability.v0``), over the instances ``reachable_sets`` evaluated, and their unweighted
    mean over the places (docs/ethucy.md)."""
    settings = method_resources.settings
    evaluated = method_resources.instances[
        method_resources.instances["instance_id"].isin(reachable_sets["instance_id"])
    ]
    p0, _, truth = instance_arrays(evaluated)
    chunk_values = observed_chunks(method_resources.chunks, evaluated["chunk_id"])
    v0 = sets_velocity(evaluated, chunk_values, settings, settings.options.dt)
    forecast = constant_velocity(p0, v0, truth.shape[1], settings.options.dt)
    ade, fde = displacement_errors(forecast, truth)
    table = displacement_table(
        evaluated["intersection"].to_numpy(), evaluated["track_id"].to_numpy(), ade, fde
    )
    markdown = displacement_markdown(table, truth.shape[1], settings.options.dt)
    logger.info("constant velocity (v0: %s):\n%s", settings.v0, markdown)
    return table, markdown


def set_centre_errors(
    reachable_sets: pd.DataFrame, calibration_sets: pd.DataFrame, dt: float = DT
) -> tuple[pd.DataFrame, str]:
    """ADE / FDE of every method's set centres beside constant velocity (the physics bound's
    centre), over the rows the calibrated numbers are for: the out-of-fold ``reachable_sets``
    (CV) or the test rows of ``calibration_sets`` (no CV: train-only history)."""
    rows, per_fold = _calibrated_rows(reachable_sets, calibration_sets)
    table = centre_errors(rows)
    steps = int(rows["centre_error_per_step"].map(len).max()) if len(rows) else 0
    note = "Out-of-fold rows (CV)" if per_fold else "Test tracks, train-only history (no CV)"
    markdown = centre_errors_markdown(table, steps, dt, note)
    logger.info("set centres:\n%s", markdown)
    return table, markdown
