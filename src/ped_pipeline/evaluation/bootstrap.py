"""The track bootstrap of the calibration summary (docs/calibration.md): coverage and calibrated
area pooled over folds, with intervals from resampling tracks (a track = the base pedestrian with
all its ``~n`` parts), λ re-calibrated on every resample."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd

from .calibration import RANK_SLACK, calibrate, checked_gauges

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
    gauges = checked_gauges(gauges)
    calibration = None if calibration is None else checked_gauges(calibration)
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
            rank = np.ceil((n_cal + 1) * level - RANK_SLACK)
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
