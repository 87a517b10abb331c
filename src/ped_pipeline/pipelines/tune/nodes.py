"""Nodes of the tune pipeline: a thin adapter of ``ped_pipeline.scale.search``."""

from __future__ import annotations

import logging

import mlflow
import pandas as pd
import yaml

from ped_pipeline.scale.search import (
    OBJECTIVE,
    TuneSettings,
    nested,
    run_search,
    search_data,
)
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.settings import ReachabilityConfig, with_dt

logger = logging.getLogger(__name__)


def tune_hyperparameters(  # noqa: PLR0917 (a Kedro node: one argument per input)
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    tracks: pd.DataFrame,
    tune: dict,
    train: dict,
    cluster: dict,
    reachability: dict,
    evaluation: dict,
    dt: float,
) -> tuple[str, pd.DataFrame, dict]:
    """Ray Tune over ``tune.space`` on the train + validation tracks; each trial an MLflow run
    nested under this run's (logged from this process). Returns the best values as the YAML
    ``kedro run --config`` reads (``run: {params: ...}``), one row per trial, and the parent
    run's metrics; the parent run also gets the best values as ``best.<key>`` parameters.
    ``dt``: the data's sample period, reachability's ``options.dt``."""
    settings = TuneSettings.from_params(tune)
    reachability = with_dt(reachability, dt)
    base = {
        "train": train,
        "cluster": cluster,
        "reachability": reachability,
        "evaluation": evaluation,
    }
    instances = None
    if settings.objective == "calibrated_area":
        steps = ReachabilityConfig.from_params(reachability).selection.steps
        instances = build_instances(tracks, None, horizon=steps)
    data = search_data(chunks, track_split, instances, train, settings.objective)
    parent = mlflow.active_run()
    outcome = run_search(
        settings,
        base,
        data,
        tracking_uri=mlflow.get_tracking_uri() if parent else None,
        experiment_name=mlflow.get_experiment(parent.info.experiment_id).name if parent else None,
        parent_run_id=parent.info.run_id if parent else None,
    )
    trials = outcome.trials
    failed = int((trials["status"] == "ERROR").sum())
    logger.info(
        "tune: %d trials (%d failed), objective %s; best %.6g with %s",
        len(trials),
        failed,
        settings.objective,
        outcome.best_objective,
        outcome.best,
    )
    if parent:
        mlflow.log_params({f"best.{k}": v for k, v in outcome.best.items()})
    best = yaml.safe_dump({"run": {"params": nested(outcome.best)}}, sort_keys=False)
    header = (
        f"# Best of {len(trials)} tune trials ({settings.objective} {outcome.best_objective:.6g}):\n"
        "# kedro run --config this_file (add --pipelines, --env ... as usual)\n"
    )
    metrics = {
        f"best_{OBJECTIVE}": {"value": outcome.best_objective, "step": 0},
        "trials_finished": {"value": float(len(trials) - failed), "step": 0},
        "trials_failed": {"value": float(failed), "step": 0},
    }
    return header + best, trials, metrics
