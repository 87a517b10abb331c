"""The track bootstrap of the calibration summary (docs/calibration.md): coverage, coverage of the
path and calibrated area pooled over folds, with intervals from resampling tracks (a track = the
base pedestrian with all its ``~n`` parts), λ re-calibrated on every resample."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ped_pipeline.selection.unions import UnionTable

from .calibration import (
    PARTS,
    PER_STEP,
    RANK_SLACK,
    calibrate,
    checked_gauges,
    path_coverage,
    path_gauge_table,
)

REFERENCE = "physics"  # the method every area ratio divides by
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
    "path_coverage",
    "path_coverage_low",
    "path_coverage_high",
)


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
    target: str = PER_STEP,
) -> pd.DataFrame:
    """One row per method × level × step, pooled over folds (:data:`SUMMARY_COLUMNS`).

    Calibrated as :func:`calibrate` does (cross-conformal over the folds of ``gauges``, or split
    conformal from ``calibration``; λ per step or, ``target`` ``whole_path``, one λ for the
    path). ``n``: calibrated instances, ``tracks``: their base pedestrians, ``calibratable``: no
    λ = ∞; coverage, mean and median calibrated area, the ratio of the mean area to
    ``reference``'s at the same level and step, and ``path_coverage``: the share of instances
    inside at every step 1 … k (:func:`~.calibration.path_coverage`; at the last step the whole
    path).

    The ``interval`` (90 %) bounds of coverage, mean area and ratio are percentiles over
    ``resamples`` bootstrap resamples of tracks (seeded): each resample draws the tracks with
    replacement (a track's instances go together; in split conformal the calibration and the test
    tracks each), **re-calibrates** λ on it and recomputes coverage and area, so the intervals
    include λ's own sampling variation. The same resamples serve every method, so the ratio pairs
    a method with the reference on the same tracks. ``interval_steps``: the steps that get
    intervals (None: all; each costs O(resamples · instances) per method and fold), NaN elsewhere.
    """
    gauges = checked_gauges(gauges)
    calibration = None if calibration is None else checked_gauges(calibration)
    _, rows = calibrate(gauges, levels, calibration=calibration, target=target)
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
    path_point = keys.merge(path_coverage(rows), on=["method", "level", "step"], how="left")
    ref = _reference_index(keys, reference)
    rng = np.random.default_rng(seed)
    test_weights = _track_weights(gauges["base_track"], resamples, rng)
    cal_weights = (
        None if calibration is None else _track_weights(calibration["base_track"], resamples, rng)
    )
    coverage_b = np.full((resamples, len(keys)), np.nan)
    area_b = np.full((resamples, len(keys)), np.nan)
    path_b = np.full((resamples, len(keys)), np.nan)
    column = {key: i for i, key in enumerate(keys.itertuples(index=False, name=None))}
    # λ comes from the calibration gauges: per step, or each instance's path gauge at every step.
    source = gauges if calibration is None else calibration
    lambda_source = source if target == PER_STEP else path_gauge_table(source)
    resampled = gauges if interval_steps is None else gauges[gauges["step"].isin(interval_steps)]
    for (method, step), test in resampled.groupby(["method", "step"], sort=False):
        cal = lambda_source[(lambda_source["method"] == method) & (lambda_source["step"] == step)]
        if calibration is None:
            parts = [
                (cal[cal["fold"] != f], test_weights, test[test["fold"] == f], test_weights)
                for f in np.unique(test["fold"])
            ]
        else:
            parts = [(cal, cal_weights, test, test_weights)]
        covered, count, area = _resampled_calibration(parts, levels)
        for j, level in enumerate(levels):
            at = column[(method, float(level), int(step))]
            with np.errstate(invalid="ignore", divide="ignore"):
                coverage_b[:, at] = covered[j] / count
                area_b[:, at] = area[j] / count
    report_steps = sorted(resampled["step"].unique())
    for method, test in gauges.groupby("method", sort=False):
        steps, covered, count = _resampled_path_coverage(
            lambda_source[lambda_source["method"] == method],
            test_weights if calibration is None else cal_weights,
            test,
            test_weights,
            levels=levels,
            report_steps=report_steps,
            cross=calibration is None,
        )
        for j, level in enumerate(levels):
            for i, step in enumerate(steps):
                with np.errstate(invalid="ignore", divide="ignore"):
                    path_b[:, column[(method, float(level), int(step))]] = covered[j, :, i] / count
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
    path_lo, path_hi = bounds(path_b)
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
        path_coverage=path_point["path_coverage"].to_numpy(),
        path_coverage_low=path_lo,
        path_coverage_high=path_hi,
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
    (levels, resamples), and the calibrated weight (resamples,), summed over the parts. A union
    row (:data:`~.calibration.PARTS`) adds its exact union area at each resample's λ, tabulated
    at the distinct λ the resamples reach (:func:`_union_area_sums`).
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
        union = (
            test[PARTS].notna().to_numpy()[order]
            if PARTS in test.columns
            else np.zeros(len(order), bool)
        )
        parts = None
        if union.any():  # the union rows' areas at λ come from their parts
            parts = UnionTable.of_encoded(test[PARTS].to_numpy()[order][union].tolist())
            area_sum = w_test[:, ~union] @ test["area"].to_numpy()[order][~union]
        else:
            area_sum = w_test @ test["area"].to_numpy()[order]
        rows = np.arange(len(w_test))
        part_covered, part_area = [], []
        for level in levels:
            rank = np.ceil((n_cal + 1) * level - RANK_SLACK)
            ok = rank <= n_cal
            lam = np.where(ok, g_cal[np.argmax(cum_cal >= rank[:, None], axis=1)], np.inf)
            inside = np.searchsorted(g_test, lam, side="right")
            part_covered.append(cum_test[rows, inside])
            with np.errstate(invalid="ignore"):  # an undrawn fold (no area) adds 0, not ∞·0
                level_area = np.where(area_sum > 0, lam * lam * area_sum, 0.0)
            if parts is not None:
                level_area = level_area + _union_area_sums(parts, w_test[:, union], lam)
            part_area.append(level_area)
        covered = covered + np.array(part_covered)
        area = area + np.array(part_area)
        count = count + n_test
    return covered, count, area


def _union_area_sums(parts: UnionTable, weights: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """(resamples,): Σ_i w_bi · A_i(λ_b), the weighted exact union areas of the union rows
    ``parts`` at each resample's λ (``weights`` (resamples, rows)); each distinct finite λ is
    computed once; ∞ where λ = ∞ and a union row was drawn."""
    out = np.zeros(len(lam))
    drawn = weights.sum(axis=1) > 0
    finite = np.isfinite(lam)
    values, which = np.unique(lam[finite], return_inverse=True)
    areas = np.stack([parts.areas(v) for v in values]) if len(values) else np.zeros((0, parts.n))
    out[finite] = np.einsum("bi,bi->b", weights[finite], areas[which])
    out[~finite & drawn] = np.inf
    return out


def _wide(rows: pd.DataFrame, weights: tuple[pd.Index, np.ndarray]):
    """One method's rows as (gauges (N, S), weights (N, resamples) as int32, folds (N,), steps),
    instances in a fixed order."""
    table = rows.pivot(index="instance_id", columns="step", values="gauge")
    first = rows.drop_duplicates("instance_id").set_index("instance_id").reindex(table.index)
    counts = np.ascontiguousarray(_weights_of(first, weights).T.astype(np.int32))
    return table.to_numpy(), counts, first["fold"].to_numpy(), table.columns.to_numpy()


def _weighted_below(cal: np.ndarray, cal_weights: np.ndarray, test: np.ndarray) -> np.ndarray:
    """(m, resamples): the weight of the calibration gauges ``cal`` (n,) strictly below each
    ``test`` gauge (m,), on every resample (``cal_weights`` (n, resamples))."""
    order = np.argsort(cal, kind="stable")
    cum = np.zeros((len(cal) + 1, cal_weights.shape[1]), dtype=cal_weights.dtype)
    np.cumsum(cal_weights[order], axis=0, out=cum[1:])
    return cum[np.searchsorted(cal[order], test, side="left")]


def _resampled_path_coverage(
    cal: pd.DataFrame,
    cal_weights: tuple[pd.Index, np.ndarray],
    test: pd.DataFrame,
    test_weights: tuple[pd.Index, np.ndarray],
    *,
    levels: Sequence[float],
    report_steps: Sequence[int],
    cross: bool,
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The weighted count of ``test`` instances inside at every step 1 … k on every bootstrap
    resample, for one method, λ_k re-calibrated per step and resample on the ``cal`` gauges
    (``cross``: each fold on the other folds' rows of ``cal``, the same instances as ``test``).

    Without computing λ: with the resample's calibration weight n_b and r = ⌈(n_b + 1)q⌉, a gauge g
    is ≤ the r-th smallest calibration gauge iff the weight of calibration gauges strictly below g
    is < r (λ = ∞ when r > n_b included); r does not depend on the step, so an instance is inside
    at steps 1 … k iff the largest of those weights over the steps is < r. Under cross-conformal
    the weight below g is that of all instances less that of g's own fold. Returns the report
    steps, the covered weight (levels, resamples, report steps) and the calibrated weight
    (resamples,).
    """
    g_test, w_test, f_test, steps = _wide(test, test_weights)
    g_cal, w_cal, f_cal, _ = _wide(cal, cal_weights)
    at = [int(k) for k in steps if k in set(report_steps)]
    folds = np.unique(f_test) if cross else np.array([0])
    own = [np.flatnonzero(f_test == f) for f in folds]
    n_cal = w_cal.sum(axis=0)  # (B,)
    if cross:  # per fold: all calibration weight less the fold's own, then per test instance
        n_cal = n_cal[None, :] - np.stack([w_cal[f_cal == f].sum(axis=0) for f in folds])
        n_cal = n_cal[np.searchsorted(folds, f_test)]
    ranks = [np.ceil((n_cal + 1) * level - RANK_SLACK) for level in levels]
    most_below = np.zeros_like(w_test)  # the largest weight below over the steps so far
    covered = np.zeros((len(levels), w_test.shape[1], len(at)))
    for k, step in enumerate(steps[: np.searchsorted(steps, max(at, default=0), "right")]):
        below = _weighted_below(g_cal[:, k], w_cal, g_test[:, k])
        if cross:
            for rows in own:
                below[rows] -= _weighted_below(g_cal[rows, k], w_cal[rows], g_test[rows, k])
        np.maximum(most_below, below, out=most_below)
        if step in at:
            for j, rank in enumerate(ranks):
                covered[j, :, at.index(step)] = ((most_below < rank) * w_test).sum(axis=0)
    return at, covered, w_test.sum(axis=0, dtype=np.float64)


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
