"""Every method's calibrated mean area by an inner cross-validation by track over the train +
validation tracks: the tune pipeline's objective (docs/scale.md) and the measure behind the
predictor's default method (docs/predict.md). The test tracks never enter.

The engine of the reachability stage (``selection.engine.run_methods`` with ``cv_folds`` inner
folds, the cluster spaces fitted on each fold's history), then cross-conformal λ per fold
(``evaluation.calibration``) and the mean calibrated area at the final step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import pandas as pd

from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.settings import ReachabilitySettings

from .adaptive import difficulty_table, difficulty_tracks, fit_fold_difficulties, with_adaptive
from .calibration import ALL_FOLDS, AdaptiveSettings, calibrate, gauge_table
from .method_table import ClusterProducts, method_table

SELECTION_SPLITS = ("train", "validation")  # the tracks a choice of settings or method may see


def selection_tracks(track_split: pd.DataFrame) -> pd.DataFrame:
    """The train and validation rows of ``track_split`` (never the test tracks)."""
    return track_split[track_split["split"].isin(SELECTION_SPLITS)].reset_index(drop=True)


def inner_cv_gauges(  # noqa: PLR0913 (the engine's inputs)
    instances: pd.DataFrame,
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    chunk_labels: pd.DataFrame | None,
    *,
    settings: ReachabilitySettings,
    products: ClusterProducts,
    methods: Sequence[str],
    inner_folds: int,
    n_jobs: int = 1,
    adaptive: AdaptiveSettings | None = None,
) -> pd.DataFrame:
    """The gauge table (``calibration.gauge_table``) of ``methods`` over the train + validation
    tracks' instances, each predicted in an inner CV by track of ``inner_folds`` folds with
    history from the other folds (whatever ``settings.cv_by`` the run's own evaluation uses).
    With ``adaptive`` enabled also every method as ``<method>_adaptive``: each inner fold's
    gauges divided by the difficulty fitted on that fold's history tracks (``products``'
    ``chunk_context`` gives its context features), as the run's own CV does."""
    pool = selection_tracks(track_split)
    kept = set(pool["track_id"])
    chunks = chunks[chunks["track_id"].isin(kept)]
    instances = instances[instances["track_id"].isin(kept)].reset_index(drop=True)
    inner = replace(
        settings,
        methods=list(methods),
        cv_folds=inner_folds,
        cv_by="track",
        intersections=None,
        n_jobs=n_jobs,
        backend="process",
        progress=False,
    )
    rows = run_methods(
        instances,
        chunks,
        pool,
        chunk_labels,
        settings=inner,
        options=inner.options,
        methods=method_table(inner, instances, chunks, pool, products),
    )
    if adaptive is not None and adaptive.enabled and len(rows):
        context = products.chunk_context
        if context is None:
            context = pd.DataFrame({"chunk_id": pd.Series(dtype=str)})
        tracks = difficulty_tracks(instances, pool, inner)
        tracks.pop(ALL_FOLDS)  # each inner fold's model; none for new pedestrians here
        models = fit_fold_difficulties(
            instances, chunks, context, tracks, settings=adaptive, dt=inner.options.dt
        )
        difficulty = difficulty_table(
            models, rows, instances, chunks, context, dt=inner.options.dt, per_fold=True
        )
        rows = with_adaptive(rows, difficulty)
    return gauge_table(rows)


def calibrated_mean_areas(gauges: pd.DataFrame, levels: Sequence[float]) -> pd.DataFrame:
    """Per method and level, cross-conformal over the gauges' folds, at the final step: ``n``
    instances, ``tracks``, ``coverage`` and ``mean_area`` (m², the mean calibrated area)."""
    _, calibrated = calibrate(gauges, levels)
    final = calibrated[calibrated["step"] == calibrated["step"].max()]
    return (
        final.groupby(["method", "level"], sort=False)
        .agg(
            step=("step", "first"),
            n=("covered", "size"),
            tracks=("base_track", "nunique"),
            coverage=("covered", "mean"),
            mean_area=("calibrated_area", "mean"),
        )
        .reset_index()
    )
