"""Conformal calibration of reachable sets: the core (docs/calibration.md).

Every prediction has a *gauge* per step k, the smallest s ≥ 0 with the truth in c_k + s·(R_k − c_k)
(:meth:`~ped_pipeline.reachability.Zonotope.gauge`). Scaling R_k about its centre by λ_k covers
the truth iff gauge ≤ λ_k, and multiplies its area by λ_k². With the n calibration gauges of a
method and step, λ_k = the ⌈(n+1)q⌉-th smallest (no interpolation) gives coverage ≥ q for a new
instance exchangeable with them (split conformal); λ = ∞ ("not calibratable") when ⌈(n+1)q⌉ > n.

* :func:`split_conformal`: λ from a separate calibration set (without CV: the validation
  tracks' instances; fold ``validation``).
* :func:`cross_conformal`: with CV folds by track, fold f's λ from the other folds' gauges, and
  fold ``all`` from all N out-of-fold gauges (for new pedestrians).
* ``target``: ``per_step`` (default) calibrates λ_k per step, so coverage holds at each step;
  ``whole_path`` calibrates one λ for the whole path from each instance's *path gauge*, its
  largest gauge over the steps (:func:`path_gauges`), and applies it to every step, so the share
  of instances inside at all steps is what is targeted.
* :func:`calibrate` applies either. Built on it: :mod:`.bootstrap` (the summary pooled over folds
  with intervals from resampling tracks) and :mod:`.calibration_report` (Markdown, the
  coverage-area figure, the report of the reachability stage, Table I at equal coverage).

The tables are long: one row per instance × method × step (× level once calibrated).

A union method's set (``selection.unions``: per step the union of convex parts, each scaled
about its own centre) has gauge = the smallest of its parts' and is calibrated by the same λ; only
its area at λ is not λ²·area: its gauge rows carry the parts (column :data:`PARTS`) and
:func:`apply_calibration` computes the union's area at λ exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import field
from typing import Annotated

import numpy as np
import pandas as pd
from pydantic import Field

from ped_pipeline.parameter_model import section
from ped_pipeline.selection.unions import UNION_PARTS, UnionTable
from ped_pipeline.trajectories import base_track_ids

ALL_FOLDS = "all"
SPLIT_FOLD = "validation"  # the fold label of split conformal λ: from the validation tracks' gauges
PREDICTOR_FOLDS = (ALL_FOLDS, SPLIT_FOLD)  # the λ rows a predictor applies (docs/predict.md)
GAUGE_COLUMNS = ("instance_id", "track_id", "base_track", "fold", "method", "step", "gauge", "area")
LAMBDA_COLUMNS = ("method", "level", "step", "fold", "n", "rank", "lambda")
RANK_SLACK = 1e-9  # ⌈(n+1)q⌉ of a product that should be an integer, despite round-off
PER_STEP = "per_step"  # λ_k per step: the truth inside at each step k with probability ≥ q
WHOLE_PATH = "whole_path"  # one λ: the truth inside at every step with probability ≥ q
TARGETS = (PER_STEP, WHOLE_PATH)
# The optional gauge-table column of a union row: its parts at that step (reachable_sets'
# ``union_parts`` entry of the step); None on the rows of a single set.
PARTS = "parts"


# ---------------------------------------------------------------------------------- settings
ADAPTIVE_FEATURES = (
    "speed",
    "acceleration",
    "heading_change",
    "window_speed",
    "signal_state",
    "signal_age_s",
    "region",
    "crosswalk_remaining_m",
    "motion",
    "time_standing_s",
)


@section("calibration.adaptive")
class AdaptiveSettings:
    """``calibration.adaptive``: locally adaptive calibration (:mod:`.adaptive`): every gauge
    divided by a difficulty d_k(x) fitted on train tracks, λ from the normalised gauges."""

    enabled: Annotated[
        bool,
        Field(
            description="false: plain calibration only; true: also every method as "
            "<method>_adaptive, reported beside the plain one"
        ),
    ] = False
    features: Annotated[
        tuple[str, ...],
        Field(
            description="causal features at t0 of the difficulty model: observed motion (speed, "
            "acceleration, heading_change, window_speed) and chunk_context columns"
        ),
    ] = ADAPTIVE_FEATURES
    v0_rows: Annotated[
        int, Field(description="rows of the causal velocity of the features and the residual")
    ] = 8
    floor_m: Annotated[
        float, Field(description="m added to the residual before its log (d_k ≥ about this)")
    ] = 0.05
    quantiles: Annotated[
        tuple[float, ...],
        Field(
            description="candidate conditional quantiles of the residual that d_k(x) predicts "
            "(0.5: the median); the inner selection on the train tracks picks one"
        ),
    ] = (0.5, 0.9)
    exponents: Annotated[
        tuple[float, ...],
        Field(
            description="candidate exponents γ: the gauges are divided by d_k(x)^γ (0: plain "
            "calibration, 1: full normalisation); the inner selection picks one"
        ),
    ] = (0.0, 0.25, 0.5, 0.75, 1.0)
    selection_level: Annotated[
        float, Field(description="the coverage level of the inner selection's objective")
    ] = 0.95
    inner_folds: Annotated[
        int, Field(description="folds by track of the inner selection on the train tracks")
    ] = 3
    step_stride: Annotated[
        int, Field(description="the model is fitted at every step_stride-th step and the last")
    ] = 3
    max_iter: Annotated[int, Field(description="boosting iterations")] = 200
    learning_rate: Annotated[float, Field(description="boosting learning rate")] = 0.05
    max_leaf_nodes: Annotated[int, Field(description="leaves per tree")] = 15
    min_samples_leaf: Annotated[int, Field(description="fewest training rows in a leaf")] = 40
    seed: Annotated[int, Field(description="the boosting's random state")] = 0

    def __post_init__(self) -> None:
        unknown = set(self.features) - set(ADAPTIVE_FEATURES)
        if unknown or not self.features:
            raise ValueError(
                f"calibration.adaptive.features must name some of {ADAPTIVE_FEATURES}, got "
                f"{list(self.features)}"
            )
        if not self.quantiles or not all(
            0 < q < 1 for q in (*self.quantiles, self.selection_level)
        ):
            raise ValueError(
                "calibration.adaptive.quantiles and selection_level must lie in (0, 1), got "
                f"{list(self.quantiles)}, {self.selection_level}"
            )
        if not self.exponents or min(self.exponents) < 0 or self.inner_folds < 2:
            raise ValueError(
                "calibration.adaptive.exponents must be ≥ 0 (at least one) and inner_folds ≥ 2, "
                f"got {list(self.exponents)}, {self.inner_folds}"
            )
        if self.floor_m <= 0 or self.step_stride < 1 or self.v0_rows < 1:
            raise ValueError(
                "calibration.adaptive: floor_m must be > 0, step_stride and v0_rows ≥ 1, got "
                f"{self.floor_m}, {self.step_stride}, {self.v0_rows}"
            )


@section("calibration")
class CalibrationSettings:
    """The ``calibration:`` parameters (conf/base/parameters_calibration.yml)."""

    levels: Annotated[
        tuple[float, ...],
        Field(description="coverage levels q: λ_k = the ⌈(n+1)q⌉-th smallest gauge per step"),
    ] = (0.90, 0.95, 0.99)
    table_level: Annotated[float, Field(description="the level of the equal-coverage Table I")] = (
        0.95
    )
    resamples: Annotated[
        int, Field(description="bootstrap resamples of tracks for the intervals")
    ] = 1000
    interval: Annotated[float, Field(description="nominal coverage of those intervals")] = 0.90
    seed: Annotated[int, Field(description="resampling seed")] = 42
    target: Annotated[
        str,
        Field(
            description="per_step: λ_k per step, coverage targeted at each step; whole_path: one λ "
            "from each instance's largest gauge over the steps, applied to every step, the share "
            "of paths inside at all steps targeted"
        ),
    ] = PER_STEP
    groups: Annotated[
        tuple[str, ...],
        Field(
            description="chunk_context columns whose combinations are the context groups of the "
            "per-group coverage table (calibration_by_context)"
        ),
    ] = ("signal_state", "motion")
    mondrian: Annotated[
        tuple[str, ...] | None,
        Field(
            description="null: one pooled λ (the predictor's); [columns]: also a Mondrian λ per "
            "combination of these chunk_context columns, from its own calibration gauges (the "
            "pooled λ where too few), reported per group beside the pooled"
        ),
    ] = None
    adaptive: Annotated[
        AdaptiveSettings,
        Field(
            description="locally adaptive calibration (enabled: also every method as "
            "<method>_adaptive, its gauges ÷ a difficulty fitted on train tracks)"
        ),
    ] = field(default_factory=AdaptiveSettings)
    flag_min_instances: Annotated[
        int, Field(description="a context group is flagged from this many instances on")
    ] = 50
    flag_shortfall: Annotated[
        float, Field(description="… when its coverage is more than this under its level")
    ] = 0.05

    def __post_init__(self) -> None:
        checked_target(self.target)
        if self.mondrian is not None and not self.mondrian:
            raise ValueError("calibration.mondrian must be null or name at least one column")
        for q in (*self.levels, self.table_level, self.interval):
            if not 0.0 < q < 1.0:
                raise ValueError(f"calibration levels must lie in (0, 1), got {q}")
        if int(self.resamples) < 1:
            raise ValueError(f"calibration.resamples must be ≥ 1, got {self.resamples}")


# ---------------------------------------------------------------------------------- tables
def gauge_table(reachable_sets: pd.DataFrame) -> pd.DataFrame:
    """The long gauge table (:data:`GAUGE_COLUMNS`) of ``reachable_sets`` rows, one row per
    instance × method × step k = 1 … S, from their ``gauge_per_step`` and ``area_per_step`` lists.
    ``fold``: the row's fold (0 without CV), ``base_track``: its base pedestrian. Where
    ``reachable_sets`` has union rows (its ``union_parts`` column), a :data:`PARTS` column holds
    each union row's parts at the step (None elsewhere)."""
    missing = {
        "instance_id",
        "track_id",
        "fold",
        "method",
        "gauge_per_step",
        "area_per_step",
    } - set(reachable_sets.columns)
    if missing:
        raise ValueError(f"reachable_sets lacks columns {sorted(missing)}")
    if reachable_sets.empty:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in GAUGE_COLUMNS})
    gauge = np.stack(reachable_sets["gauge_per_step"].to_numpy()).astype(np.float64)
    area = np.stack(reachable_sets["area_per_step"].to_numpy()).astype(np.float64)
    steps = gauge.shape[1]

    def repeat(column: str) -> np.ndarray:
        return np.repeat(reachable_sets[column].to_numpy(), steps)

    table = pd.DataFrame(
        {
            "instance_id": repeat("instance_id"),
            "track_id": repeat("track_id"),
            "base_track": np.repeat(base_track_ids(reachable_sets["track_id"]), steps),
            "fold": repeat("fold").astype(np.int64),
            "method": repeat("method"),
            "step": np.tile(np.arange(1, steps + 1), len(reachable_sets)),
            "gauge": gauge.ravel(),
            "area": area.ravel(),
        }
    )
    if UNION_PARTS in reachable_sets.columns:
        table[PARTS] = [
            None if not _is_union(parts) else part
            for parts in reachable_sets[UNION_PARTS]
            for part in (_steps_of(parts, steps))
        ]
    return checked_gauges(table)


def _is_union(parts) -> bool:
    """Whether a ``union_parts`` entry holds parts (plain rows hold None or NaN)."""
    return parts is not None and not (isinstance(parts, float) and math.isnan(parts))


def _steps_of(parts, steps: int) -> list:
    """A ``union_parts`` entry as one item per step (None × steps for a plain row)."""
    if not _is_union(parts):
        return [None] * steps
    if len(parts) != steps:
        raise ValueError(f"{UNION_PARTS}: {len(parts)} steps of parts, the row has {steps} gauges")
    return list(parts)


def checked_gauges(gauges: pd.DataFrame) -> pd.DataFrame:
    """The gauge table, validated: every column present, gauges ≥ 0 and not NaN, a track in one
    fold only (folds are by track)."""
    missing = set(GAUGE_COLUMNS) - set(gauges.columns) - {"base_track"}
    if missing:
        raise ValueError(f"the gauge table lacks columns {sorted(missing)}")
    if "base_track" not in gauges.columns:
        gauges = gauges.assign(base_track=base_track_ids(gauges["track_id"]))
    bad = gauges["gauge"].isna() | (gauges["gauge"] < 0)
    if bad.any():
        row = gauges[bad].iloc[0]
        raise ValueError(
            f"{int(bad.sum())} gauges are NaN or negative (first: instance {row['instance_id']}, "
            f"method {row['method']}, step {row['step']}: {row['gauge']})"
        )
    folds_per_track = gauges.groupby("base_track")["fold"].nunique()
    if (folds_per_track > 1).any():
        raise ValueError(
            f"track {folds_per_track.index[folds_per_track > 1][0]} is in several folds: "
            "calibration folds must be by track"
        )
    return gauges


# ---------------------------------------------------------------------------------- λ
def conformal_rank(n: int, level: float) -> int:
    """⌈(n+1)·q⌉: the order statistic of n calibration gauges that gives coverage ≥ q."""
    if not 0 < level < 1:
        raise ValueError(f"calibration level must be in (0, 1), got {level!r}")
    return math.ceil((n + 1) * level - RANK_SLACK)


def conformal_lambda(gauges: np.ndarray, level: float) -> np.ndarray:
    """λ per column of ``gauges`` (n, …): the ⌈(n+1)q⌉-th smallest along axis 0, no
    interpolation; ∞ when ⌈(n+1)q⌉ > n (not calibratable, n = 0 included)."""
    g = np.asarray(gauges, dtype=np.float64)
    rank = conformal_rank(len(g), level)
    if rank > len(g):
        return np.full(g.shape[1:], np.inf)
    return np.partition(g, rank - 1, axis=0)[rank - 1]


def path_gauge_table(gauges: pd.DataFrame) -> pd.DataFrame:
    """The gauge table with every gauge replaced by its instance's *path gauge*, its largest
    gauge over the steps: the smallest common scale of all its sets that keeps the whole path
    inside (the calibration gauge of the :data:`WHOLE_PATH` target)."""
    largest = gauges.groupby(["method", "instance_id"], sort=False)["gauge"].transform("max")
    return gauges.assign(gauge=largest.to_numpy())


def checked_target(target: str) -> str:
    """``target`` if it is one of :data:`TARGETS`, else a one-line error naming the parameter."""
    if target not in TARGETS:
        raise ValueError(f"calibration.target must be one of {TARGETS}, got {target!r}")
    return target


def _gauge_matrices(gauges: pd.DataFrame, target: str = PER_STEP):
    """Per method: (instance folds (N,), steps (S,), gauges (N, S)), instances in a fixed order;
    with ``target`` :data:`WHOLE_PATH` every step holds the instance's path gauge."""
    if checked_target(target) == WHOLE_PATH:
        gauges = path_gauge_table(gauges)
    for method, rows in gauges.groupby("method", sort=False):
        wide = rows.pivot(index="instance_id", columns="step", values="gauge")
        if wide.isna().any().any():
            raise ValueError(f"method {method}: not every instance has a gauge at every step")
        fold = rows.drop_duplicates("instance_id").set_index("instance_id")["fold"]
        yield method, fold.reindex(wide.index).to_numpy(), wide.columns.to_numpy(), wide.to_numpy()


def _lambda_rows(method, level, steps, fold, matrix) -> list[dict]:
    lam = conformal_lambda(matrix, level)
    n = len(matrix)
    rank = conformal_rank(n, level)
    return [
        {
            "method": method,
            "level": float(level),
            "step": int(k),
            "fold": fold,
            "n": n,
            "rank": rank,
            "lambda": float(v),
        }
        for k, v in zip(steps, lam, strict=True)
    ]


def split_conformal(
    calibration: pd.DataFrame, levels: Sequence[float], *, target: str = PER_STEP
) -> pd.DataFrame:
    """λ per method, level and step from a separate calibration set's gauge table; fold
    :data:`SPLIT_FOLD` (``validation``: without CV the calibration set is the validation tracks').

    Columns :data:`LAMBDA_COLUMNS` (``n``: calibration gauges, ``rank``: ⌈(n+1)q⌉). ``target``
    :data:`WHOLE_PATH`: one λ per method and level from the path gauges, in every step's row.
    """
    calibration = checked_gauges(calibration)
    rows = []
    for method, _, steps, matrix in _gauge_matrices(calibration, target):
        for level in levels:
            rows += _lambda_rows(method, level, steps, SPLIT_FOLD, matrix)
    return pd.DataFrame(rows, columns=list(LAMBDA_COLUMNS))


def cross_conformal(
    gauges: pd.DataFrame, levels: Sequence[float], *, target: str = PER_STEP
) -> pd.DataFrame:
    """Cross-conformal λ from the out-of-fold gauges of a CV by track.

    Fold f's λ comes from the gauges of every other fold (never from fold f, whose tracks it
    calibrates); fold ``all`` from all N gauges (for new pedestrians, with sets from the full
    history). ``fold`` is a string column (``"0"``, ``"1"`` …, ``"all"``); columns
    :data:`LAMBDA_COLUMNS`. ``target`` :data:`WHOLE_PATH`: one λ per method, level and fold from
    the path gauges, in every step's row.
    """
    gauges = checked_gauges(gauges)
    rows = []
    for method, fold, steps, matrix in _gauge_matrices(gauges, target):
        for level in levels:
            for f in np.unique(fold):
                rows += _lambda_rows(method, level, steps, str(f), matrix[fold != f])
            rows += _lambda_rows(method, level, steps, ALL_FOLDS, matrix)
    return pd.DataFrame(rows, columns=list(LAMBDA_COLUMNS))


# ---------------------------------------------------------------------------------- applying λ
def apply_calibration(
    gauges: pd.DataFrame, lambdas: pd.DataFrame, *, per_fold: bool
) -> pd.DataFrame:
    """Each gauge row × level with its λ: ``covered`` = gauge ≤ λ, ``calibrated_area`` = λ²·area
    (R_k scaled by λ about its centre; ∞ when λ = ∞); a union row (:data:`PARTS`): the exact area
    of the union of its parts, each scaled by λ about its own centre.

    ``per_fold``: each instance takes its own fold's λ (cross-conformal); otherwise fold
    :data:`SPLIT_FOLD` (split conformal: the instances are not the calibration set's).
    """
    gauges = checked_gauges(gauges)
    key = gauges["fold"].astype(str) if per_fold else pd.Series(SPLIT_FOLD, index=gauges.index)
    out = gauges.assign(_fold=key.to_numpy(), _row=np.arange(len(gauges))).merge(
        lambdas[["method", "level", "step", "fold", "lambda"]].rename(columns={"fold": "_fold"}),
        on=["method", "step", "_fold"],
        how="left",
        validate="many_to_many",
    )
    if out["lambda"].isna().any():
        row = out[out["lambda"].isna()].iloc[0]
        raise ValueError(
            f"no λ for method {row['method']}, step {row['step']}, fold {row['_fold']}: "
            "calibrate the same methods, steps and folds"
        )
    lam = out["lambda"].to_numpy()
    out["covered"] = out["gauge"].to_numpy() <= lam
    with np.errstate(invalid="ignore"):
        out["calibrated_area"] = np.where(np.isinf(lam), np.inf, lam * lam * out["area"].to_numpy())
    if PARTS in gauges.columns and gauges[PARTS].notna().any():
        out["calibrated_area"] = _union_areas(gauges, out, lam)
    return out.drop(columns=["_fold", "_row"])


def _union_areas(gauges: pd.DataFrame, out: pd.DataFrame, lam: np.ndarray) -> np.ndarray:
    """``out``'s calibrated areas with each union row's replaced by the exact area of its parts
    scaled by its λ: the parts read once (each gauge row), their union computed per level."""
    union = np.flatnonzero(gauges[PARTS].notna().to_numpy())
    table = UnionTable.of_encoded(gauges[PARTS].to_numpy()[union].tolist())
    position = np.full(len(gauges), -1)
    position[union] = np.arange(len(union))
    at = position[out["_row"].to_numpy()]
    area = out["calibrated_area"].to_numpy(dtype=np.float64).copy()
    level = out["level"].to_numpy()
    for value in np.unique(level):
        rows = np.flatnonzero((at >= 0) & (level == value))  # each union row once per level
        scale = np.ones(table.n)
        scale[at[rows]] = lam[rows]
        area[rows] = table.areas(scale)[at[rows]]
    return area


def calibrate(
    gauges: pd.DataFrame,
    levels: Sequence[float],
    *,
    calibration: pd.DataFrame | None = None,
    target: str = PER_STEP,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """λ table and the calibrated rows of ``gauges``: cross-conformal over its folds, or split
    conformal from a separate ``calibration`` gauge table (without CV); λ per step or, with
    ``target`` :data:`WHOLE_PATH`, one λ for the whole path."""
    if calibration is None:
        lambdas = cross_conformal(gauges, levels, target=target)
        return lambdas, apply_calibration(gauges, lambdas, per_fold=True)
    lambdas = split_conformal(calibration, levels, target=target)
    return lambdas, apply_calibration(gauges, lambdas, per_fold=False)


def path_coverage(rows: pd.DataFrame) -> pd.DataFrame:
    """Coverage of the path up to each step: per method, level and step k, the share of
    instances of the calibrated ``rows`` (:func:`apply_calibration`) inside at every step 1 … k
    (``method, level, step, path_coverage``); at the last step, the whole path."""
    ordered = rows.sort_values("step", kind="stable")
    inside = ordered.groupby(["method", "level", "instance_id"], sort=False)["covered"].cummin()
    return (
        ordered.assign(path_coverage=inside.astype(np.float64))
        .groupby(["method", "level", "step"], sort=False)["path_coverage"]
        .mean()
        .reset_index()
    )
