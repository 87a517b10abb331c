"""Locally adaptive calibration (docs/calibration.md, "Locally adaptive calibration").

A set's size should follow how hard its pedestrian is to predict (a standing pedestrian may start
walking, a walker may stop). Each instance gets a *difficulty* d_k(x) > 0 per step k: a
predicted conditional quantile of its constant-velocity residual |p_{t0+k} − p0 − k·dt·v0| (v0
the causal backward difference) raised to an exponent γ, from causal features at t0
(:func:`difficulty_features`), by one scikit-learn model with k as a feature
(:func:`fit_difficulty`: boosted trees, pinball loss on the log residual). The quantile and γ
are chosen on the model's own train tracks by an inner cross-fit (:func:`select_difficulty`;
γ = 0 is plain calibration). The method's gauge g is divided by d_k(x); λ_k is
calibrated on the normalised gauges by the same conformal code, and a test set is scaled by
λ_k·d_k(x) about its centre: it covers iff g / d_k(x) ≤ λ_k, its area is (λ_k·d_k(x))² × the
set's. :func:`adaptive_sets` writes exactly that as ``reachable_sets`` rows of a method
``<method>_adaptive`` (gauges ÷ d, areas × d²), so every calibration table treats it as a
method of its own, beside the plain one.

Which tracks a difficulty is fitted on (:func:`difficulty_tracks`), so that no gauge is ever
normalised by a model that saw its track's future:

* split conformal (no CV): the train tracks of ``calibration_plan`` (the history of the sets;
  no part of a validation or test pedestrian), one model (label ``validation``) for the
  calibration and the calibrated instances alike;
* cross-conformal (CV): per fold f, its history tracks (every track outside fold f), the model
  that normalises fold f's out-of-fold gauges, as fold f's sets were built from that history
  (CV+: fold f's λ comes from the other folds' gauges, each normalised by its own fold's model);
  label ``all``: every history track, for new pedestrians (the predictor's, as fold ``all``'s λ).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.ensemble import HistGradientBoostingRegressor

from ped_pipeline.selection.folds import calibration_plan, plan_folds
from ped_pipeline.selection.instances import assign_folds, instance_arrays, observed_chunks
from ped_pipeline.selection.physics import causal_velocity
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.trajectories import base_track_ids
from ped_pipeline.trajectories.context import UNKNOWN

from .calibration import ALL_FOLDS, SPLIT_FOLD, AdaptiveSettings, conformal_lambda

ADAPTIVE_SUFFIX = "_adaptive"  # <method>_adaptive: valid in MLflow metric names, unlike "+"
MOTION_FEATURES = ("speed", "acceleration", "heading_change", "window_speed")
CATEGORICAL_FEATURES = ("signal_state", "region", "motion")
HEADING_MIN_SPEED = 0.2  # m/s: slower, a heading is noise, so the heading change is unknown (NaN)
STEP = "step"  # the model's feature of the step k
DIFFICULTY_COLUMNS = ("instance_id", "fold", "difficulty_per_step")


# ---------------------------------------------------------------------------------- features
def difficulty_features(
    instances: pd.DataFrame,
    chunk_values: Mapping[str, np.ndarray],
    chunk_context: pd.DataFrame,
    settings: AdaptiveSettings,
    dt: float,
) -> pd.DataFrame:
    """The model's features of every instance at its t0 (one row per instance, in order), from
    its observed chunk's positions (``chunk_values``: chunk id → (L, ≥ 2) rows, as
    ``observed_chunks`` gives them) and its ``chunk_context`` row (instance id = chunk id;
    none: ``unknown`` / NaN). Nothing after t0: ``speed`` |v0| with v0 the backward difference
    over ``v0_rows``, ``acceleration`` the change of speed from the ``v0_rows`` before, per
    second, ``heading_change`` the turn (rad, |wrapped|) between the first and the last ``v0_rows``
    of the window, ``window_speed`` the net displacement over the window per second."""
    rows = int(settings.v0_rows)
    if len(instances) == 0:
        return pd.DataFrame({name: pd.Series(dtype=object) for name in settings.features})
    past = np.stack([chunk_values[c][:, :2] for c in instances["chunk_id"]])
    length = past.shape[1]
    if length < 2 * rows + 1:
        raise ValueError(
            f"calibration.adaptive.v0_rows={rows} needs observed chunks of at least {2 * rows + 1} "
            f"rows, got {length}: set calibration.adaptive.v0_rows to {(length - 1) // 2} or less"
        )
    v_now = causal_velocity(past, rows, dt)
    v_before = causal_velocity(past[:, :-rows], rows, dt)
    v_first = (past[:, rows] - past[:, 0]) / (rows * dt)
    speed, speed_before = np.hypot(*v_now.T), np.hypot(*v_before.T)
    turn = np.arctan2(v_now[:, 1], v_now[:, 0]) - np.arctan2(v_first[:, 1], v_first[:, 0])
    turn = np.abs((turn + np.pi) % (2 * np.pi) - np.pi)
    slow = (speed < HEADING_MIN_SPEED) | (np.hypot(*v_first.T) < HEADING_MIN_SPEED)
    motion = {
        "speed": speed,
        "acceleration": (speed - speed_before) / (rows * dt),
        "heading_change": np.where(slow, np.nan, turn),
        "window_speed": np.hypot(*(past[:, -1] - past[:, 0]).T) / ((length - 1) * dt),
    }
    missing = set(settings.features) - set(MOTION_FEATURES) - set(chunk_context.columns)
    if missing:
        raise ValueError(
            f"calibration.adaptive.features names {sorted(missing)}, which chunk_context lacks "
            f"(it has {sorted(chunk_context.columns)})"
        )
    context = chunk_context.drop_duplicates("chunk_id").set_index("chunk_id")
    joined = context.reindex(instances["instance_id"].to_numpy())
    out = {}
    for name in settings.features:
        if name in MOTION_FEATURES:
            out[name] = motion[name]
        elif name in CATEGORICAL_FEATURES:
            values = joined[name].astype(object)
            out[name] = values.where(values.notna(), UNKNOWN).astype(str).to_numpy()
        else:
            out[name] = joined[name].to_numpy(dtype=np.float64)
    return pd.DataFrame(out, index=pd.RangeIndex(len(instances)))


def cv_residuals(
    instances: pd.DataFrame, chunk_values: Mapping[str, np.ndarray], v0_rows: int, dt: float
) -> np.ndarray:
    """(N, S): |p_{t0+k} − p0 − k·dt·v0| per instance and step, v0 the causal backward difference
    over ``v0_rows`` observed rows (the difficulty model's target; it reads the future)."""
    p0, _, truth = instance_arrays(instances)
    if len(instances) == 0:
        return np.zeros((0, truth.shape[1]))
    past = np.stack([chunk_values[c][:, :2] for c in instances["chunk_id"]])
    v0 = causal_velocity(past, v0_rows, dt)
    t = np.arange(1, truth.shape[1] + 1) * dt
    forecast = p0[:, None, :] + t[None, :, None] * v0[:, None, :]
    return np.hypot(*(truth - forecast).transpose(2, 0, 1))


# ---------------------------------------------------------------------------------- the model
@dataclass(frozen=True)
class DifficultyModel:
    """A fitted difficulty: d_k(x) for k = 1 … ``steps`` (:meth:`predict`).

    Attributes:
        settings: the ``calibration.adaptive`` it was fitted with.
        estimator: the boosted trees on (features, k) → log(residual + floor), at ``quantile``.
        columns: the features it reads: those with a known value in training (an all-NaN one,
            e.g. a context column of data without context, carries nothing and is left out).
        categories: every categorical feature's training values (others read as missing).
        steps: the horizon S.
        tracks: the tracks it was fitted on (sorted), for the reports and the leak checks.
        quantile: the residual's conditional quantile it predicts (chosen by the selection).
        exponent: γ, d_k(x) = the predicted quantile ^ γ (chosen by the selection; 0: plain).
        selection: the inner selection's objective per candidate (``quantile``, ``exponent``,
            ``objective``: calibrated area ÷ plain on the held-out train tracks; NaN: one
            candidate, no selection).
    """

    settings: AdaptiveSettings
    estimator: HistGradientBoostingRegressor
    columns: tuple[str, ...]
    categories: dict[str, tuple[str, ...]]
    steps: int
    tracks: tuple[str, ...]
    quantile: float
    exponent: float
    selection: pd.DataFrame

    def predict(self, features: pd.DataFrame) -> np.ndarray:
        """(N, steps) difficulties d_k(x) > 0 of ``features`` (:func:`difficulty_features`)."""
        steps = np.arange(1, self.steps + 1)
        design = _design(features[list(self.columns)], steps, self.categories)
        log_d = self.estimator.predict(design)
        return np.exp(self.exponent * log_d.reshape(len(features), self.steps))


def _design(
    features: pd.DataFrame, steps: np.ndarray, categories: Mapping[str, tuple[str, ...]]
) -> pd.DataFrame:
    """Every instance × step as one row: the features repeated, categoricals as pandas
    categories of the training values (an unseen one is missing), and the step k."""
    features = features.reset_index(drop=True)
    repeated = features.loc[features.index.repeat(len(steps))].reset_index(drop=True)
    for name, values in categories.items():
        repeated[name] = pd.Categorical(repeated[name], categories=list(values))
    repeated[STEP] = np.tile(steps, len(features)).astype(np.float64)
    return repeated


def _boosted(  # noqa: PLR0913 (the training rows and settings, by name)
    features: pd.DataFrame,
    residuals: np.ndarray,
    steps: np.ndarray,
    categories: Mapping[str, tuple[str, ...]],
    settings: AdaptiveSettings,
    *,
    quantile: float,
) -> HistGradientBoostingRegressor:
    """Boosted trees (features, k) → log(residual_k + floor) at the given steps, pinball loss
    of ``quantile`` (0.5: L1, the median)."""
    estimator = HistGradientBoostingRegressor(
        loss="quantile",
        quantile=quantile,
        learning_rate=settings.learning_rate,
        max_iter=settings.max_iter,
        max_leaf_nodes=settings.max_leaf_nodes,
        min_samples_leaf=settings.min_samples_leaf,
        categorical_features="from_dtype",
        early_stopping=False,  # every row is a train track's: no validation split inside
        random_state=settings.seed,
    )
    target = np.log(residuals[:, steps - 1] + settings.floor_m).ravel()
    return estimator.fit(_design(features, steps, categories), target)


def proxy_area_ratio(residuals: np.ndarray, difficulty: np.ndarray, level: float) -> float:
    """The selection's objective: discs of radius λ_k·d_k about the constant-velocity forecast
    (a method-free gauge: the residual) calibrated to ``level`` at each step, their mean area
    summed over the steps ÷ that of discs of radius λ_k alone (plain calibration); < 1: the
    difficulty shrinks the sets at equal coverage."""
    adaptive = conformal_lambda(residuals / difficulty, level) ** 2 * (difficulty**2).mean(axis=0)
    plain = conformal_lambda(residuals, level) ** 2
    return float(adaptive.sum() / plain.sum())


def select_difficulty(  # noqa: PLR0913 (the training rows and settings, by name)
    features: pd.DataFrame,
    residuals: np.ndarray,
    track_ids: np.ndarray,
    steps: np.ndarray,
    categories: Mapping[str, tuple[str, ...]],
    *,
    settings: AdaptiveSettings,
) -> pd.DataFrame:
    """The objective (:func:`proxy_area_ratio` at ``selection_level``) of every candidate
    quantile × exponent, by an inner cross-fit over ``inner_folds`` folds of the given (train)
    tracks: each held-out fold's difficulty from a model fitted on the other folds."""
    folds = assign_folds(track_ids, settings.inner_folds, settings.seed)
    fold = folds.reindex(track_ids).to_numpy()
    held_out = residuals[:, steps - 1]
    rows = []
    for quantile in settings.quantiles:
        log_d = np.zeros_like(held_out)
        for f in np.unique(fold):
            out = fold == f
            model = _boosted(
                features[~out], residuals[~out], steps, categories, settings, quantile=quantile
            )
            log_d[out] = model.predict(_design(features[out], steps, categories)).reshape(
                int(out.sum()), len(steps)
            )
        for exponent in settings.exponents:
            objective = proxy_area_ratio(
                held_out, np.exp(exponent * log_d), settings.selection_level
            )
            rows.append({"quantile": quantile, "exponent": exponent, "objective": objective})
    return pd.DataFrame(rows)


def fit_difficulty(
    features: pd.DataFrame,
    residuals: np.ndarray,
    settings: AdaptiveSettings,
    track_ids: np.ndarray,
) -> DifficultyModel:
    """The one fit of the difficulty, on the given (train) instances only: ``features`` (N, …),
    ``residuals`` (N, S) (:func:`cv_residuals`), ``track_ids`` (N,) their tracks. The quantile and
    the exponent γ are chosen by :func:`select_difficulty` (the smallest objective; ties: the
    smaller γ) unless there is one candidate of each; then the boosted trees (scikit-learn,
    pinball loss, log residual + ``floor_m``) are fitted on all of them at every
    ``step_stride``-th step and the last, k a feature."""
    n, horizon = residuals.shape
    track_ids = np.asarray(track_ids, dtype=object)
    if n == 0:
        raise ValueError("calibration.adaptive: no train instance to fit the difficulty on")
    stride = settings.step_stride
    steps = np.unique(np.r_[np.arange(stride, horizon + 1, stride), horizon])
    features = features.loc[:, features.notna().any(axis=0).to_numpy()]
    categories = {
        name: tuple(sorted(set(features[name])))
        for name in features
        if name in CATEGORICAL_FEATURES
    }
    candidates = len(settings.quantiles) * len(settings.exponents)
    if candidates == 1:
        selection = pd.DataFrame(
            {"quantile": settings.quantiles, "exponent": settings.exponents, "objective": np.nan}
        )
    else:
        tracks = len(set(base_track_ids(track_ids)))
        if tracks < settings.inner_folds:
            raise ValueError(
                f"calibration.adaptive.inner_folds={settings.inner_folds} exceeds the {tracks} "
                "train tracks of the difficulty"
            )
        selection = select_difficulty(
            features, residuals, track_ids, steps, categories, settings=settings
        )
    best = selection.iloc[0 if candidates == 1 else int(np.argmin(selection["objective"]))]
    estimator = _boosted(
        features, residuals, steps, categories, settings, quantile=float(best["quantile"])
    )
    return DifficultyModel(
        settings,
        estimator,
        tuple(features.columns),
        categories,
        horizon,
        tuple(sorted(set(track_ids))),
        float(best["quantile"]),
        float(best["exponent"]),
        selection,
    )


# ---------------------------------------------------------------------------------- the folds
def difficulty_tracks(
    instances: pd.DataFrame, track_split: pd.DataFrame, settings: SelectionSettings
) -> dict[str, set]:
    """Fold label → the tracks its difficulty is fitted on (module docstring): without CV
    {``validation``: the train-only history of ``calibration_plan``}; with CV {"f": fold f's
    history, …, ``all``: their union}."""
    if settings.cv_folds is None:
        _, plan = calibration_plan(instances, track_split, settings)
        return {SPLIT_FOLD: set(plan[0][0])}
    _, plan = plan_folds(instances, track_split, settings)
    tracks = {str(f): set(history) for f, (history, _) in plan.items()}
    return tracks | {ALL_FOLDS: set().union(*tracks.values())}


def fit_fold_difficulties(  # noqa: PLR0913 (the run's tables and settings, by name)
    instances: pd.DataFrame,
    chunks: pd.DataFrame,
    chunk_context: pd.DataFrame,
    fit_tracks: Mapping[str, set],
    *,
    settings: AdaptiveSettings,
    dt: float,
) -> dict[str, DifficultyModel]:
    """One :func:`fit_difficulty` per fold label, on the instances of that label's tracks only."""
    models = {}
    for label, tracks in fit_tracks.items():
        train = instances[instances["track_id"].isin(tracks)].reset_index(drop=True)
        values = observed_chunks(chunks, train["chunk_id"])
        features = difficulty_features(train, values, chunk_context, settings, dt)
        residuals = cv_residuals(train, values, settings.v0_rows, dt)
        models[label] = fit_difficulty(features, residuals, settings, train["track_id"].to_numpy())
    return models


def difficulty_table(  # noqa: PLR0913 (the run's tables, by name)
    models: Mapping[str, DifficultyModel],
    rows: pd.DataFrame,
    instances: pd.DataFrame,
    chunks: pd.DataFrame,
    chunk_context: pd.DataFrame,
    *,
    dt: float,
    per_fold: bool,
) -> pd.DataFrame:
    """d_k(x) of every instance of ``rows`` (``reachable_sets`` rows: ``instance_id``, ``fold``)
    under the model of its fold (``per_fold``, CV: its fold's; else ``validation``'s):
    :data:`DIFFICULTY_COLUMNS`, ``fold`` the label, ``difficulty_per_step`` a list of S."""
    pairs = rows[["instance_id", "fold"]].drop_duplicates("instance_id")
    labels = pairs["fold"].astype(str) if per_fold else pd.Series(SPLIT_FOLD, index=pairs.index)
    by_id = instances.drop_duplicates("instance_id").set_index("instance_id")
    parts = []
    for label, ids in pairs["instance_id"].groupby(labels.to_numpy(), sort=True):
        if label not in models:
            raise ValueError(f"no difficulty model for fold {label} (models: {sorted(models)})")
        model = models[label]
        chosen = by_id.loc[ids.to_numpy()].reset_index()
        values = observed_chunks(chunks, chosen["chunk_id"])
        features = difficulty_features(chosen, values, chunk_context, model.settings, dt)
        difficulty = model.predict(features)
        parts.append(
            pd.DataFrame(
                {
                    "instance_id": chosen["instance_id"].to_numpy(),
                    "fold": label,
                    "difficulty_per_step": list(difficulty),
                }
            )
        )
    if not parts:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in DIFFICULTY_COLUMNS})
    return pd.concat(parts, ignore_index=True)[list(DIFFICULTY_COLUMNS)]


# ---------------------------------------------------------------------------------- the sets
def adaptive_sets(sets: pd.DataFrame, difficulty: pd.DataFrame) -> pd.DataFrame:
    """``sets`` (``reachable_sets`` rows) as the rows of ``<method>_adaptive``: each gauge divided
    by its instance's d_k(x), each area multiplied by d_k(x)², so the conformal code's λ_k scales
    the set by λ_k·d_k(x). Every instance of ``sets`` must have a difficulty of its horizon."""
    if sets.empty:
        return sets
    d = difficulty.drop_duplicates("instance_id").set_index("instance_id")["difficulty_per_step"]
    matched = d.reindex(sets["instance_id"].to_numpy())
    if matched.isna().any():
        missing = sets["instance_id"].to_numpy()[matched.isna().to_numpy()][0]
        raise ValueError(f"no difficulty for instance {missing} (calibration.adaptive)")
    scale = np.stack(matched.to_numpy()).astype(np.float64)
    gauge = np.stack(sets["gauge_per_step"].to_numpy()).astype(np.float64)
    area = np.stack(sets["area_per_step"].to_numpy()).astype(np.float64)
    if scale.shape != gauge.shape:
        raise ValueError(
            f"difficulties of {scale.shape[1]} steps for sets of {gauge.shape[1]} steps"
        )
    return sets.assign(
        method=sets["method"].astype(str) + ADAPTIVE_SUFFIX,
        gauge_per_step=list(gauge / scale),
        area_per_step=list(area * scale * scale),
    )


def with_adaptive(sets: pd.DataFrame, difficulty: pd.DataFrame) -> pd.DataFrame:
    """``sets`` and below them their :func:`adaptive_sets` rows (``sets`` alone without
    difficulties: the option is off)."""
    if difficulty.empty or sets.empty:
        return sets
    return pd.concat([sets, adaptive_sets(sets, difficulty)], ignore_index=True)
