"""Nodes of the nested_selection pipeline: a thin adapter of ``ped_pipeline.scale.nested_selection``."""

from __future__ import annotations

import logging

import pandas as pd

from ped_pipeline.errors import UserError
from ped_pipeline.evaluation.calibration import CalibrationSettings
from ped_pipeline.predict.default_method import smallest_method
from ped_pipeline.scale.nested_selection import (
    NestedSelectionSettings,
    RunTables,
    held_out_intersections,
    held_out_report,
    nested_held_out,
)
from ped_pipeline.scale.search import TuneSettings
from ped_pipeline.selection.settings import PHYSICS, ReachabilityConfig, with_dt

logger = logging.getLogger(__name__)


def nested_selection(  # noqa: PLR0913, PLR0917 (a Kedro node: one argument per input)
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    instances: pd.DataFrame,
    chunk_labels: pd.DataFrame,
    nested: dict,
    tune: dict,
    train: dict,
    cluster: dict,
    reachability: dict,
    evaluation: dict,
    calibration: dict,
    dt: float,
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Each held-out intersection in turn: the setting chosen on the others' train + validation
    tracks (``tune.objective``'s inner CV over ``nested_selection.grid``), the default method by
    the predictor's rule on them, then every method of ``reachability.methods`` scored on the
    held-out tracks (split conformal). The report (one row per held-out intersection × method ×
    level), the candidates' objectives and the default method's metrics per intersection."""
    settings = NestedSelectionSettings.from_params(nested)
    tune_settings = TuneSettings.from_params(tune)
    calibration_settings = CalibrationSettings.from_params(calibration)
    reachability = with_dt(reachability, dt)
    run = ReachabilityConfig.from_params(reachability)
    if PHYSICS not in run.methods:
        raise UserError(
            "nested_selection: reachability.methods must hold physics (the calibrated box every "
            f"ratio divides by), got {run.methods}"
        )
    base = {
        "train": train,
        "cluster": cluster,
        "reachability": reachability,
        "evaluation": evaluation,
    }
    tables = RunTables(chunks, track_split, instances, chunk_labels)
    reports, candidates, metrics = [], [], {}
    for held_out in held_out_intersections(track_split, settings.held_out, run.intersections):
        outcome = nested_held_out(
            tables,
            held_out,
            base,
            settings.grid,
            tune_settings,
            methods=run.methods,
            default_rule=smallest_method,
            n_jobs=run.n_jobs,
        )
        report = held_out_report(
            outcome,
            settings.levels,
            resamples=calibration_settings.resamples,
            interval=calibration_settings.interval,
            seed=calibration_settings.seed,
        )
        reports.append(report)
        candidates.append(outcome.candidates)
        for row in report[report["default"]].itertuples():
            for name in ("coverage", "mean_area", "ratio_to_box", "n"):
                metrics[f"{held_out}.default.{name}_{round(row.level * 100)}"] = {
                    "value": float(getattr(row, name)),
                    "step": 0,
                }
        logger.info(
            "nested selection, held out %s (default %s):\n%s",
            held_out,
            outcome.default_method,
            report.to_string(index=False),
        )
    return pd.concat(reports, ignore_index=True), pd.concat(candidates, ignore_index=True), metrics
