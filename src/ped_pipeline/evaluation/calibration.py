"""Conformal calibration of reachable sets: methods compared at equal coverage (docs/calibration.md).

Every prediction has a *gauge* per step k, the smallest s ≥ 0 with the truth in c_k + s·(R_k − c_k)
(:meth:`~ped_pipeline.reachability.Zonotope.gauge`). Scaling R_k about its centre by λ_k covers
the truth iff gauge ≤ λ_k, and multiplies its area by λ_k². With the n calibration gauges of a
method and step, λ_k = the ⌈(n+1)q⌉-th smallest (no interpolation) gives coverage ≥ q for a new
instance exchangeable with them (split conformal); λ = ∞ ("not calibratable") when ⌈(n+1)q⌉ > n.

* :func:`split_conformal`: λ from a separate calibration set (without CV: the validation
  tracks' instances; fold ``validation``).
* :func:`cross_conformal`: with CV folds by track, fold f's λ from the other folds' gauges, and
  fold ``all`` from all N out-of-fold gauges (for new pedestrians).
* :func:`calibrate` applies either; :func:`calibration_summary` pools over folds with 90 %
  intervals from resampling tracks (a track = the base pedestrian with all its ``~n`` parts);
  :func:`coverage_area_figure` draws mean calibrated area against coverage.

The tables are long: one row per instance × method × step (× level once calibrated).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Annotated

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from pydantic import Field

from ped_pipeline.parameter_model import section
from ped_pipeline.trajectories import base_track_ids

from .figures import color, name

ALL_FOLDS = "all"
SPLIT_FOLD = "validation"  # the fold label of split conformal λ: from the validation tracks' gauges
PREDICTOR_FOLDS = (ALL_FOLDS, SPLIT_FOLD)  # the λ rows a predictor applies (docs/predict.md)
REFERENCE = "physics"
GAUGE_COLUMNS = ("instance_id", "track_id", "base_track", "fold", "method", "step", "gauge", "area")
LAMBDA_COLUMNS = ("method", "level", "step", "fold", "n", "rank", "lambda")
SUMMARY_COLUMNS = (
    "method",
    "level",
    "step",
    "n",
    "tracks",
    "calibratable",
    "coverage",
    "coverage_low",
    "coverage_high",
    "mean_area",
    "mean_area_low",
    "mean_area_high",
    "median_area",
    "area_ratio_to_physics",
    "area_ratio_low",
    "area_ratio_high",
)
NOT_CALIBRATABLE = "not calibratable: no validation or no test instances"
_RANK_SLACK = 1e-9  # ⌈(n+1)q⌉ of a product that should be an integer, despite round-off


# ---------------------------------------------------------------------------------- settings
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

    def __post_init__(self) -> None:
        for q in (*self.levels, self.table_level, self.interval):
            if not 0.0 < q < 1.0:
                raise ValueError(f"calibration levels must lie in (0, 1), got {q}")
        if int(self.resamples) < 1:
            raise ValueError(f"calibration.resamples must be ≥ 1, got {self.resamples}")


# ---------------------------------------------------------------------------------- tables
def gauge_table(reachable_sets: pd.DataFrame) -> pd.DataFrame:
    """The long gauge table (:data:`GAUGE_COLUMNS`) of ``reachable_sets`` rows, one row per
    instance × method × step k = 1 … S, from their ``gauge_per_step`` and ``area_per_step`` lists.
    ``fold``: the row's fold (0 without CV), ``base_track``: its base pedestrian."""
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
    return _checked(table)


def _checked(gauges: pd.DataFrame) -> pd.DataFrame:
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
    return math.ceil((n + 1) * level - _RANK_SLACK)


def conformal_lambda(gauges: np.ndarray, level: float) -> np.ndarray:
    """λ per column of ``gauges`` (n, …): the ⌈(n+1)q⌉-th smallest along axis 0, no
    interpolation; ∞ when ⌈(n+1)q⌉ > n (not calibratable, n = 0 included)."""
    g = np.asarray(gauges, dtype=np.float64)
    rank = conformal_rank(len(g), level)
    if rank > len(g):
        return np.full(g.shape[1:], np.inf)
    return np.partition(g, rank - 1, axis=0)[rank - 1]


def _gauge_matrices(gauges: pd.DataFrame):
    """Per method: (instance folds (N,), steps (S,), gauges (N, S)), instances in a fixed order."""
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


def split_conformal(calibration: pd.DataFrame, levels: Sequence[float]) -> pd.DataFrame:
    """λ per method, level and step from a separate calibration set's gauge table; fold
    :data:`SPLIT_FOLD` (``validation``: without CV the calibration set is the validation tracks').

    Columns :data:`LAMBDA_COLUMNS` (``n``: calibration gauges, ``rank``: ⌈(n+1)q⌉).
    """
    calibration = _checked(calibration)
    rows = []
    for method, _, steps, matrix in _gauge_matrices(calibration):
        for level in levels:
            rows += _lambda_rows(method, level, steps, SPLIT_FOLD, matrix)
    return pd.DataFrame(rows, columns=list(LAMBDA_COLUMNS))


def cross_conformal(gauges: pd.DataFrame, levels: Sequence[float]) -> pd.DataFrame:
    """Cross-conformal λ from the out-of-fold gauges of a CV by track.

    Fold f's λ comes from the gauges of every other fold (never from fold f, whose tracks it
    calibrates); fold ``all`` from all N gauges (for new pedestrians, with sets from the full
    history). ``fold`` is a string column (``"0"``, ``"1"`` …, ``"all"``); columns
    :data:`LAMBDA_COLUMNS`.
    """
    gauges = _checked(gauges)
    rows = []
    for method, fold, steps, matrix in _gauge_matrices(gauges):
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
    (R_k scaled by λ about its centre; ∞ when λ = ∞).

    ``per_fold``: each instance takes its own fold's λ (cross-conformal); otherwise fold
    :data:`SPLIT_FOLD` (split conformal: the instances are not the calibration set's).
    """
    gauges = _checked(gauges)
    key = gauges["fold"].astype(str) if per_fold else pd.Series(SPLIT_FOLD, index=gauges.index)
    out = gauges.assign(_fold=key.to_numpy()).merge(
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
    return out.drop(columns="_fold")


def calibrate(
    gauges: pd.DataFrame,
    levels: Sequence[float],
    *,
    calibration: pd.DataFrame | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """λ table and the calibrated rows of ``gauges``: cross-conformal over its folds, or split
    conformal from a separate ``calibration`` gauge table (without CV)."""
    if calibration is None:
        lambdas = cross_conformal(gauges, levels)
        return lambdas, apply_calibration(gauges, lambdas, per_fold=True)
    lambdas = split_conformal(calibration, levels)
    return lambdas, apply_calibration(gauges, lambdas, per_fold=False)


# ---------------------------------------------------------------------------------- summary
def calibration_summary(
    gauges: pd.DataFrame,
    levels: Sequence[float],
    *,
    calibration: pd.DataFrame | None = None,
    reference: str = REFERENCE,
    resamples: int = 1000,
    interval: float = 0.90,
    seed: int = 42,
    interval_steps: Sequence[int] | None = None,
) -> pd.DataFrame:
    """One row per method × level × step, pooled over folds (:data:`SUMMARY_COLUMNS`).

    Calibrated as :func:`calibrate` does (cross-conformal over the folds of ``gauges``, or split
    conformal from ``calibration``). ``n``: calibrated instances, ``tracks``: their base
    pedestrians, ``calibratable``: no λ = ∞; coverage, mean and median calibrated area, and the
    ratio of the mean area to ``reference``'s at the same level and step.

    The ``interval`` (90 %) bounds of coverage, mean area and ratio are percentiles over
    ``resamples`` bootstrap resamples of tracks (seeded): each resample draws the tracks with
    replacement (a track's instances go together; in split conformal the calibration and the test
    tracks each), **re-calibrates** λ on it and recomputes coverage and area, so the intervals
    include λ's own sampling variation. The same resamples serve every method, so the ratio pairs
    a method with the reference on the same tracks. ``interval_steps``: the steps that get
    intervals (None: all; each costs O(resamples · instances) per method and fold), NaN elsewhere.
    """
    gauges = _checked(gauges)
    calibration = None if calibration is None else _checked(calibration)
    _, rows = calibrate(gauges, levels, calibration=calibration)
    groups = rows.groupby(["method", "level", "step"], sort=False)
    keys = pd.DataFrame(list(groups.groups), columns=["method", "level", "step"])
    point = groups.agg(
        n=("covered", "size"),
        tracks=("base_track", "nunique"),
        coverage=("covered", "mean"),
        mean_area=("calibrated_area", "mean"),
        median_area=("calibrated_area", "median"),
        infinite=("lambda", lambda v: bool(np.isinf(v).any())),
    ).reset_index(drop=True)
    ref = _reference_index(keys, reference)
    rng = np.random.default_rng(seed)
    test_weights = _track_weights(gauges["base_track"], resamples, rng)
    cal_weights = (
        None if calibration is None else _track_weights(calibration["base_track"], resamples, rng)
    )
    coverage_b = np.full((resamples, len(keys)), np.nan)
    area_b = np.full((resamples, len(keys)), np.nan)
    column = {key: i for i, key in enumerate(keys.itertuples(index=False, name=None))}
    resampled = gauges if interval_steps is None else gauges[gauges["step"].isin(interval_steps)]
    for (method, step), test in resampled.groupby(["method", "step"], sort=False):
        if calibration is None:
            parts = [
                (test[test["fold"] != f], test_weights, test[test["fold"] == f], test_weights)
                for f in np.unique(test["fold"])
            ]
        else:
            cal = calibration[(calibration["method"] == method) & (calibration["step"] == step)]
            parts = [(cal, cal_weights, test, test_weights)]
        covered, count, area = _resampled_calibration(parts, levels)
        for j, level in enumerate(levels):
            at = column[(method, float(level), int(step))]
            with np.errstate(invalid="ignore", divide="ignore"):
                coverage_b[:, at] = covered[j] / count
                area_b[:, at] = area[j] / count
    tail = 100 * (1 - interval) / 2

    def bounds(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with warnings.catch_warnings():  # an all-NaN column (no interval here) gives NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            # resample values themselves (no interpolation between them: ∞ stays ∞)
            low, high = np.nanpercentile(b, [tail, 100 - tail], axis=0, method="nearest")
        return low, high

    cov_lo, cov_hi = bounds(coverage_b)
    area_lo, area_hi = bounds(area_b)
    ratio_lo, ratio_hi = bounds(_ratio(area_b, ref))
    summary = keys.assign(
        n=point["n"].to_numpy(np.int64),
        tracks=point["tracks"].to_numpy(np.int64),
        calibratable=~point["infinite"].to_numpy(bool),
        coverage=point["coverage"].to_numpy(),
        coverage_low=cov_lo,
        coverage_high=cov_hi,
        mean_area=point["mean_area"].to_numpy(),
        mean_area_low=area_lo,
        mean_area_high=area_hi,
        median_area=point["median_area"].to_numpy(),
        area_ratio_to_physics=_ratio(point["mean_area"].to_numpy(), ref),
        area_ratio_low=ratio_lo,
        area_ratio_high=ratio_hi,
    )
    return summary[list(SUMMARY_COLUMNS)]


def _track_weights(
    base_track: pd.Series, resamples: int, rng: np.random.Generator
) -> tuple[pd.Index, np.ndarray]:
    """The base tracks and their bootstrap counts (resamples, tracks): multinomial draws of as
    many tracks as there are, with replacement."""
    tracks = pd.Index(sorted(base_track.unique()))
    counts = rng.multinomial(len(tracks), np.full(len(tracks), 1.0 / len(tracks)), resamples)
    return tracks, counts.astype(np.float64)


def _weights_of(rows: pd.DataFrame, weights: tuple[pd.Index, np.ndarray]) -> np.ndarray:
    """(resamples, len(rows)): each row's track count in every resample."""
    tracks, counts = weights
    return counts[:, tracks.get_indexer(rows["base_track"])]


def _resampled_calibration(
    parts: list[tuple[pd.DataFrame, tuple, pd.DataFrame, tuple]], levels: Sequence[float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted conformal calibration on every bootstrap resample at once, for one method and step.

    ``parts``: (calibration rows, their :func:`_track_weights`, calibrated rows, theirs) per
    fold. A resample repeats each track's instances as often as the track was drawn, so λ is the
    smallest gauge whose cumulative weight in gauge order reaches ⌈(n_b + 1)q⌉ (n_b the resample's
    calibration size), ∞ beyond n_b. Returns the covered weight and the calibrated area sum, each
    (levels, resamples), and the calibrated weight (resamples,), summed over the parts.
    """
    covered = area = count = 0.0
    for cal, cal_w, test, test_w in parts:
        order = np.argsort(cal["gauge"].to_numpy(), kind="stable")
        g_cal = cal["gauge"].to_numpy()[order]
        w_cal = _weights_of(cal, cal_w)[:, order]
        cum_cal = np.cumsum(w_cal, axis=1)  # (B, n_cal)
        n_cal = cum_cal[:, -1]
        order = np.argsort(test["gauge"].to_numpy(), kind="stable")
        g_test = test["gauge"].to_numpy()[order]
        w_test = _weights_of(test, test_w)[:, order]
        cum_test = np.concatenate([np.zeros((len(w_test), 1)), np.cumsum(w_test, axis=1)], axis=1)
        n_test = cum_test[:, -1]
        area_sum = w_test @ test["area"].to_numpy()[order]
        rows = np.arange(len(w_test))
        part_covered, part_area = [], []
        for level in levels:
            rank = np.ceil((n_cal + 1) * level - _RANK_SLACK)
            ok = rank <= n_cal
            lam = np.where(ok, g_cal[np.argmax(cum_cal >= rank[:, None], axis=1)], np.inf)
            inside = np.searchsorted(g_test, lam, side="right")
            part_covered.append(cum_test[rows, inside])
            with np.errstate(invalid="ignore"):  # an undrawn fold (no area) adds 0, not ∞·0
                part_area.append(np.where(area_sum > 0, lam * lam * area_sum, 0.0))
        covered = covered + np.array(part_covered)
        area = area + np.array(part_area)
        count = count + n_test
    return covered, count, area


def _reference_index(keys: pd.DataFrame, reference: str) -> np.ndarray:
    """Position of the reference row of the same level and step for every row (−1: none)."""
    at = {
        (row.level, row.step): i
        for i, row in enumerate(keys.itertuples(index=False))
        if row.method == reference
    }
    return np.array([at.get((r.level, r.step), -1) for r in keys.itertuples(index=False)])


def _ratio(mean_area: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """mean area ÷ the reference's, along the last axis (NaN without a reference row or with an
    infinite reference area)."""
    reference = np.take(mean_area, np.maximum(ref, 0), axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.isinf(reference), np.nan, mean_area / reference)
    return np.where(ref < 0, np.nan, ratio)


def summary_markdown(summary: pd.DataFrame) -> str:
    """The calibration summary as a Markdown table (coverage in %, areas in m², 90 % intervals)."""
    head = ["method", "level", "step", "n", "coverage", "mean area (m²)", "median area (m²)"]
    head.append("area ÷ physics")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in summary.to_dict("records"):
        cells = [
            str(r["method"]),
            f"{100 * r['level']:g} %",
            str(r["step"]),
            str(r["n"]),
            f"{100 * r['coverage']:.1f} % [{100 * r['coverage_low']:.1f}, "
            f"{100 * r['coverage_high']:.1f}]",
            f"{r['mean_area']:.2f} [{r['mean_area_low']:.2f}, {r['mean_area_high']:.2f}]",
            f"{r['median_area']:.2f}",
            f"{r['area_ratio_to_physics']:.3f} [{r['area_ratio_low']:.3f}, "
            f"{r['area_ratio_high']:.3f}]",
        ]
        if not r["calibratable"]:
            cells[4] += " (not calibratable)"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------- figure
def reference_curve(
    gauges: pd.DataFrame,
    step: int,
    *,
    method: str = REFERENCE,
    levels: Sequence[float] = tuple(np.round(np.arange(0.50, 0.996, 0.005), 3)),
    calibration: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Coverage and mean calibrated area of one method at one step over a grid of levels,
    calibrated as :func:`calibrate` does (level, coverage, mean_area; ∞ where not calibratable)."""
    pick = (gauges["method"] == method) & (gauges["step"] == step)
    cal = None
    if calibration is not None:
        cal = calibration[(calibration["method"] == method) & (calibration["step"] == step)]
    _, rows = calibrate(gauges[pick], levels, calibration=cal)
    return (
        rows.groupby("level")
        .agg(coverage=("covered", "mean"), mean_area=("calibrated_area", "mean"))
        .reset_index()
    )


def _error_bars(rows: pd.DataFrame, column: str) -> np.ndarray:
    """(2, m) distances from the point to its interval's low and high ends (matplotlib's form)."""
    point = rows[column].to_numpy()
    return np.abs(rows[[f"{column}_low", f"{column}_high"]].to_numpy().T - point)


def coverage_area_figure(
    summary: pd.DataFrame,
    reference: pd.DataFrame,
    step: int,
    *,
    dt: float = 0.1001,
    title: str = "",
) -> Figure:
    """Mean calibrated area at ``step`` (log scale) against coverage: every method of
    ``summary`` at its levels, with the 90 % intervals as error bars, and ``reference``
    (:func:`reference_curve`, the physics bound calibrated the same way) as the curve to beat."""
    fig = Figure(figsize=(7.0, 4.8))
    ax = fig.subplots()
    curve = reference[np.isfinite(reference["mean_area"])]
    ax.plot(
        100 * curve["coverage"],
        curve["mean_area"],
        color=color(REFERENCE),
        lw=1.5,
        label=f"{name(REFERENCE)} (all levels)",
    )
    at = summary[(summary["step"] == step) & np.isfinite(summary["mean_area"])]
    for i, (method, group) in enumerate(at.groupby("method", sort=False)):
        rows = group.sort_values("level")
        ax.errorbar(
            100 * rows["coverage"],
            rows["mean_area"],
            xerr=100 * _error_bars(rows, "coverage"),
            yerr=_error_bars(rows, "mean_area"),
            fmt="o-" if method != REFERENCE else "s",
            ms=4,
            lw=1,
            capsize=2,
            color=color(method, i),
            label=name(method),
        )
    ax.set_yscale("log")
    ax.set_xlabel("calibrated coverage (%)")
    ax.set_ylabel(f"mean calibrated area at {step * dt:.1f} s (m²)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"Calibrated sets at {step * dt:.1f} s: area against coverage")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------------- report
def calibration_report(
    reachable_sets: pd.DataFrame,
    settings: CalibrationSettings,
    *,
    cross_validated: bool,
    report_steps: Mapping[str, int],
    calibration_sets: pd.DataFrame | None = None,
    notes: Sequence[str] = (),
    dt: float = 0.1001,
) -> tuple[pd.DataFrame, pd.DataFrame, str, dict, Figure]:
    """λ table, summary (:data:`SUMMARY_COLUMNS`), its Markdown, MLflow metrics and the
    coverage-area figure.

    ``cross_validated``: cross-conformal over the CV folds of ``reachable_sets``. Otherwise split
    conformal on ``calibration_sets`` (``engine.calibration_plan``: rows with a ``split`` column,
    train-only history): λ from its ``validation`` rows (fold :data:`SPLIT_FOLD`), applied to its
    ``test`` rows; ``reachable_sets`` is not read. Without validation or test rows nothing is
    calibrated: the tables are empty and the Markdown says :data:`NOT_CALIBRATABLE`.
    ``report_steps``: {"4.8s": 48, …}, the steps with intervals and metrics (the last one is the
    figure's). ``notes`` are printed above the table (e.g. the encoder caveat). Metrics:
    ``<method>.area_<level %>`` (mean calibrated area), ``.coverage_<level %>`` and
    ``.lambda_<level %>`` (fold ``all`` or ``validation``) at the last report step.
    """
    step = max(report_steps.values())
    lines = ["# Calibrated reachable sets (docs/calibration.md)", ""]
    lines += [f"- {note}" for note in notes]
    calibration = None
    if cross_validated:
        gauges = gauge_table(reachable_sets)
        lines.append("- cross-conformal over the CV folds (fold f's λ from the other folds)")
    else:
        sets = calibration_sets if calibration_sets is not None else pd.DataFrame()
        split = sets["split"] if "split" in sets.columns else pd.Series(dtype=object)
        if not ((split == "validation").any() and (split == "test").any()):
            lines.append(
                f"- **{NOT_CALIBRATABLE}**: without `reachability.cv_folds`, λ comes from the "
                "validation tracks' instances and is applied to the test tracks' instances."
            )
            fig = Figure(figsize=(7.0, 4.8))
            fig.subplots().text(0.5, 0.5, NOT_CALIBRATABLE, ha="center", va="center")
            empty = pd.DataFrame({c: pd.Series(dtype=object) for c in SUMMARY_COLUMNS})
            lambdas = pd.DataFrame({c: pd.Series(dtype=object) for c in LAMBDA_COLUMNS})
            return lambdas, empty, "\n".join(lines) + "\n", {}, fig
        gauges = gauge_table(sets[split == "test"])
        calibration = gauge_table(sets[split == "validation"])
        lines.append(
            f"- split conformal: λ from {calibration['instance_id'].nunique()} instances of "
            f"{calibration['base_track'].nunique()} validation tracks, applied to "
            f"{gauges['instance_id'].nunique()} test instances; both predicted with train-only "
            "history and cluster spaces refitted on train (fold `validation`)"
        )
    lambdas, _ = calibrate(gauges, settings.levels, calibration=calibration)
    summary = calibration_summary(
        gauges,
        settings.levels,
        calibration=calibration,
        resamples=settings.resamples,
        interval=settings.interval,
        seed=settings.seed,
        interval_steps=sorted(report_steps.values()),
    )
    shown = summary[summary["step"].isin(report_steps.values())]
    lines += ["", summary_markdown(shown)]
    metrics: dict = {}
    overall = lambdas[lambdas["fold"].isin(PREDICTOR_FOLDS) & (lambdas["step"] == step)]
    for r in summary[summary["step"] == step].to_dict("records"):
        tag = f"{r['method']}.{{}}_{100 * r['level']:g}"
        for key, value in (("area", r["mean_area"]), ("coverage", r["coverage"])):
            if math.isfinite(value):
                metrics[tag.format(key)] = {"value": float(value), "step": 0}
    for r in overall.to_dict("records"):
        if math.isfinite(r["lambda"]):
            metrics[f"{r['method']}.lambda_{100 * r['level']:g}"] = {
                "value": float(r["lambda"]),
                "step": 0,
            }
    curve = reference_curve(gauges, step, calibration=calibration)
    fig = coverage_area_figure(summary, curve, step, dt=dt)
    return lambdas, summary, "\n".join(lines) + "\n", metrics, fig


def equal_coverage_table(
    reachable_sets: pd.DataFrame,
    lambdas: pd.DataFrame,
    level: float,
    step: int,
    *,
    per_fold: bool = True,
) -> pd.DataFrame:
    """Table I's average rows at equal coverage: per method, over all instances and per
    intersection, the mean and median area at ``step`` with every set scaled by its fold's λ at
    ``level`` (``per_fold``, cross-conformal; else the split conformal λ of fold ``validation``),
    and the share of instances covered (``scope, method, n, coverage, mean_area, median_area``).
    No conditioned mean: calibration is marginal, no guarantee per label."""
    columns = ["scope", "method", "level", "n", "coverage", "mean_area", "median_area"]
    chosen = lambdas[np.isclose(lambdas["level"].astype(float), level)] if len(lambdas) else lambdas
    if chosen.empty:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in columns})
    gauges = gauge_table(reachable_sets)
    rows = apply_calibration(gauges[gauges["step"] == step], chosen, per_fold=per_fold)
    where = dict(zip(reachable_sets["instance_id"], reachable_sets["intersection"], strict=False))
    rows["intersection"] = rows["instance_id"].map(where)
    out = []
    scopes = [("all", rows)] + [(str(k), g) for k, g in rows.groupby("intersection", sort=True)]
    for scope, group in scopes:
        for method, g in group.groupby("method", sort=False):
            out.append(
                {
                    "scope": scope,
                    "method": method,
                    "level": float(level),
                    "n": len(g),
                    "coverage": float(g["covered"].mean()),
                    "mean_area": float(g["calibrated_area"].mean()),
                    "median_area": float(g["calibrated_area"].median()),
                }
            )
    return pd.DataFrame(out, columns=columns)


def equal_coverage_markdown(table: pd.DataFrame, step: int, dt: float = 0.1001) -> str:
    """The equal-coverage Table I as Markdown (areas in m² at ``step``, coverage in %)."""
    if table.empty:
        return f"# Table I at equal coverage\n\n{NOT_CALIBRATABLE}\n"
    level = 100 * float(table["level"].iloc[0])
    lines = [
        f"# Table I at equal coverage ({level:g} %, final sets at {step * dt:.1f} s)",
        "",
        "Every set scaled by its method's calibrated λ (cross-conformal with CV, split conformal"
        " on the validation tracks without; docs/calibration.md); no conditioned mean"
        " (calibration is marginal).",
        "",
        "| scope | method | n | coverage | mean area (m²) | median area (m²) |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['scope']} | {r['method']} | {r['n']} | {100 * r['coverage']:.1f} % | "
        f"{r['mean_area']:.2f} | {r['median_area']:.2f} |"
        for r in table.to_dict("records")
    ]
    return "\n".join(lines) + "\n"
