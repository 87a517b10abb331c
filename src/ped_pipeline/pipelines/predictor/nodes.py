"""Nodes of the predictor pipeline: thin adapters of ``ped_pipeline.predict``."""

from __future__ import annotations

import logging
from dataclasses import replace

import pandas as pd
from mlflow.exceptions import MlflowException
from mlflow.protos.databricks_pb2 import INVALID_PARAMETER_VALUE

from ped_pipeline.encoder import TrajectoryEncoder
from ped_pipeline.evaluation.calibration import PREDICTOR_FOLDS, CalibrationSettings
from ped_pipeline.evaluation.inner_cv import inner_cv_gauges
from ped_pipeline.evaluation.method_table import MethodResources
from ped_pipeline.predict import PredictInputError
from ped_pipeline.predict.bundle import PredictorBundle, assemble_bundle
from ped_pipeline.predict.default_method import choose_default_method
from ped_pipeline.predict.predictor import Predictor
from ped_pipeline.predict.result import answers_as_dicts
from ped_pipeline.predict.settings import PredictSettings
from ped_pipeline.selection.settings import with_dt

logger = logging.getLogger(__name__)

# The request's constant columns (one value per request), beside the observed rows.
REQUEST_OPTIONS = ("method", "level", "frame", "deadline_ms", "answer")
# ``answer``: full (each set with its vertices) or compact (centre and generators only: a third
# of the bytes, for frames at 10 Hz; the vertices follow from them, docs/predict.md).
ANSWER_FORMATS = ("full", "compact")


def choose_default(
    method_resources: MethodResources, predict: dict, calibration: dict
) -> tuple[pd.DataFrame, dict]:
    """The run's default method (``predict.default_method``): every method of the run in an
    inner CV by track (``predict.inner_folds`` folds) over the train + validation tracks, with
    the run's encoder (no retraining) and cluster spaces fitted per fold; the smallest
    calibrated mean area at ``predict.level``, the box when nothing beats it; with
    ``calibration.adaptive`` enabled every method also as ``<method>_adaptive`` (a difficulty
    fitted per inner fold on its history tracks). The table (CSV in 08_reporting) and the choice
    (for the predictor folder)."""
    settings = PredictSettings.from_params(predict)
    calibration_settings = CalibrationSettings.from_params(calibration)
    settings.check_level(calibration_settings.levels)
    resources = method_resources
    evaluation = resources.evaluation
    products = replace(
        resources.products,
        raw_feature_standardiser=None,
        raw_cluster_index=None,
        transformer_cluster_index=None,
        evaluation=replace(evaluation, cv=replace(evaluation.cv, retrain_encoder=False)),
    )
    gauges = inner_cv_gauges(
        resources.instances,
        resources.chunks,
        resources.track_split,
        resources.chunk_labels,
        settings=resources.settings,
        products=products,
        methods=resources.settings.methods,
        inner_folds=settings.inner_folds,
        n_jobs=resources.settings.n_jobs,
        adaptive=calibration_settings.adaptive,
    )
    choice = choose_default_method(
        gauges,
        settings.level,
        resamples=calibration_settings.resamples,
        interval=calibration_settings.interval,
        seed=calibration_settings.seed,
    )
    logger.info(
        "default method: %s (smallest calibrated mean area at %g on the train + validation "
        "tracks, %d inner folds):\n%s",
        choice.method,
        choice.level,
        settings.inner_folds,
        choice.table.to_string(index=False),
    )
    return choice.table, choice.record()


def assemble_predictor(  # noqa: PLR0913, PLR0917 (a Kedro node: one argument per input)
    method_resources: MethodResources,
    intersection_regions: dict,
    encoder_model: TrajectoryEncoder,
    encoder_normalisation: dict,
    calibration: pd.DataFrame,
    default_method: dict,
    mondrian_calibration: pd.DataFrame,
    difficulty_models: dict,
    reachability: dict,
    cluster: dict,
    evaluation: dict,
    embed: dict,
    predict: dict,
    ingest: dict,
    chunking: dict,
    intersections: dict | None,
    dt: float,
    context: dict,
    calibration_params: dict,
) -> PredictorBundle:
    """What inference needs from this run (``predict.bundle.assemble_bundle``), saved as the
    predictor folder, with the parameters it was made with (reachability's ``options.dt``: the
    data's ``dt``; ``chunking``: the observed window a query must fill) and the default method
    (:func:`choose_default`); ``context`` and ``calibration_params``: how the live context of a
    query is derived and, with ``calibration.mondrian``, its group (``mondrian_calibration``: λ
    per group, empty without it); ``difficulty_models``: the adaptive calibration's difficulty
    per fold label, the one for new pedestrians kept (``all`` with CV, ``validation`` without;
    ``{}`` when the option is off)."""
    parameters = {
        "reachability": with_dt(reachability, dt),
        "cluster": cluster,
        "evaluation": evaluation,
        "embed": embed,
        "predict": predict,
        "ingest": ingest,  # the query's features are derived as the chunks' were
        "chunking": chunking,  # chunk_length: the query's observed window (rows at dt)
        "context": context,  # the query's live context is derived as chunk_context
        "calibration": calibration_params,  # mondrian: the columns of a query's group
        "intersections": sorted(intersections or {}),
    }
    resources = method_resources
    products = resources.products
    bundle = assemble_bundle(
        chunks=resources.chunks,
        track_split=resources.track_split,
        chunk_labels=resources.chunk_labels,
        instances=resources.instances,
        regions=intersection_regions,
        parameters=parameters,
        embeddings=products.embeddings,
        raw_standardiser=products.raw_feature_standardiser,
        raw_index=products.raw_cluster_index,
        transformer_index=products.transformer_cluster_index,
        encoder=encoder_model,
        normalisation=encoder_normalisation,
        calibration=calibration,
        default_method=default_method,
        mondrian_calibration=mondrian_calibration if len(mondrian_calibration) else None,
        chunk_context=products.chunk_context,
        difficulty=next(
            (difficulty_models[k] for k in PREDICTOR_FOLDS if k in difficulty_models), None
        ),
    )
    logger.info(
        "predictor: %d history chunks of %d intersections, a_max %.3f m/s², %s, default %s",
        bundle.history_chunks["chunk_id"].nunique(),
        bundle.history_chunks["intersection"].nunique(),
        bundle.a_max,
        "calibrated" if bundle.calibration is not None else "uncalibrated",
        default_method["method"],
    )
    return bundle


def predict_observed(predictor: Predictor, observed_tracks: pd.DataFrame) -> list[dict]:
    """The MLflow model's inference: observed tracks (docs/predict.md, "Serving") → one JSON
    answer per pedestrian × method. Optional constant columns ``method`` (comma-separated names)
    and ``level`` choose the methods and the calibration level (a number, or ``none`` for raw
    sets; absent: the run's level); ``frame`` (true) or ``deadline_ms`` make the rows a frame
    (``Predictor.predict_frame``); ``answer: compact`` leaves out the sets' vertices.

    Bad input raises an ``MlflowException`` (INVALID_PARAMETER_VALUE) with the predictor's message:
    the scoring server answers it with HTTP 400 and the message in its ``message`` field.
    """
    try:
        return _answers(predictor, observed_tracks)
    except PredictInputError as error:
        raise MlflowException(error.message, error_code=INVALID_PARAMETER_VALUE) from error


def _answers(predictor: Predictor, observed_tracks: pd.DataFrame) -> list[dict]:
    table = pd.DataFrame(observed_tracks)
    options = {}
    for column in REQUEST_OPTIONS:
        if column in table.columns:
            values = table[column].dropna().unique()
            if len(values) > 1:
                raise PredictInputError(f"column {column} must hold one value, got {list(values)}")
            if len(values):
                options[column] = values[0]
    methods = None
    if "method" in options:
        methods = [m.strip() for m in str(options["method"]).split(",") if m.strip()]
    level = options.get("level")  # a number or "none" (the column admits both)
    answer = str(options.get("answer", "full"))
    if answer not in ANSWER_FORMATS:
        raise PredictInputError(f"answer={answer!r} must be one of {', '.join(ANSWER_FORMATS)}")
    rows = table.drop(columns=[c for c in REQUEST_OPTIONS if c in table.columns])
    if bool(options.get("frame")) or "deadline_ms" in options:
        deadline = options.get("deadline_ms")
        answers = predictor.predict_frame(
            rows,
            methods=methods,
            level=level,
            deadline_ms=None if deadline is None else float(deadline),
        )
    else:
        answers = predictor.predict(rows, methods=methods, level=level)
    return answers_as_dicts(answers, vertices=answer == "full")
