"""Velocities and accelerations from positions with a causal filter (docs/data.md, "Kinematics").

The velocity at row t is the slope of the least-squares line through the positions of rows
t − W + 1 … t (W = ``ingest.causal_window``; a one-sided Savitzky–Golay filter of order 1 read at
its newest sample), and the acceleration the same slope through the velocities. Only samples at or
before t enter either, so nothing a stage derives at t₀ changes when the future changes.

Lag, for a walker whose acceleration is constant: the velocity is that of (W − 1)/2 rows earlier,
the acceleration that of W − 1 rows earlier; a position noise σ gives a velocity noise
σ·√(12 / (W(W² − 1))) / dt (W = 7: 0.3 s, 0.6 s and 1.9 σ per second).

The first rows of a track have fewer samples behind them; each uses those it has: row r < W − 1
takes the slope through its r + 1 positions, so row 0 (one position: no motion known) has v = 0
and row 1 the backward difference. Row 0's velocity is no measurement, so accelerations use the
velocities of rows ≥ 1 only: a = 0 at rows 0 and 1, then the slope through rows 1 … r. No value is
NaN. Rows are equally spaced by dt (SinD's frames, the xy ingest's grid); a track split at a gap
starts again at its row 0.

One function serves every caller (:func:`causal_features`): the ingest of every recording
(:func:`with_causal_kinematics`) and the predictor's query (``predict.observed``).
"""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd

# causal: every track's velocities and accelerations recomputed here (the default); dataset: the
# recording's own columns (SinD's smoothed vx … ay, which look ahead; xy: a centred filter).
KINEMATICS = ("causal", "dataset")
KINEMATIC_COLUMNS = ("vx", "vy", "ax", "ay")


@functools.lru_cache(maxsize=16)  # a few (window, dt) per process; every query reuses them
def slope_weights(window: int, dt: float) -> np.ndarray:
    """(window + 1, window), read-only: row n holds the weights, on lags 0 … window − 1 (lag 0 =
    the newest sample), of the least-squares slope through the newest n samples; rows 0 and 1
    are zero."""
    weights = np.zeros((window + 1, window))
    for n in range(2, window + 1):
        time = -np.arange(n) * dt  # lag j is j·dt in the past
        centred = time - time.mean()
        weights[n, :n] = centred / (centred @ centred)
    weights.flags.writeable = False
    return weights


def causal_slope(
    values: np.ndarray, row: np.ndarray, dt: float, window: int, first: int = 0
) -> np.ndarray:
    """Per row, the least-squares slope (per second) of ``values`` (N, d) over the newest
    min(window, row − first + 1) rows of its track up to it.

    ``row`` (N,) is each sample's row in its track (0 at the track's first sample; rows of a
    track consecutive in ``values``); rows before ``first`` are not used.
    """
    values = np.asarray(values, dtype=np.float64)
    row = np.asarray(row, dtype=np.int64)
    weights = slope_weights(window, dt)[np.clip(row - first + 1, 0, window)]  # (N, window)
    out = np.zeros_like(values)
    index = np.arange(len(values))
    for lag in range(1, window):
        # Differences from the newest sample: the weights sum to 0, so a constant gives exactly 0.
        # A lag a row does not use has weight 0 (its source clipped to row 0: any finite value).
        source = np.maximum(index - lag, 0)
        out += weights[:, lag, None] * (values[source] - values)
    return out


def causal_features(positions: np.ndarray, row: np.ndarray, dt: float, window: int) -> np.ndarray:
    """(N, 4) vx, vy, ax, ay of positions (N, 2), causally (the module's rule, first rows too)."""
    velocity = causal_slope(positions, row, dt, window)
    return np.hstack([velocity, causal_slope(velocity, row, dt, window, first=1)])


def with_causal_kinematics(samples: pd.DataFrame, dt: float, window: int) -> pd.DataFrame:
    """``samples`` (columns track_id, frame, x, y) with vx, vy, ax, ay recomputed per track from
    its positions in frame order; row order and other columns kept."""
    if samples.empty:
        return samples.assign(**{c: pd.Series(dtype=np.float64) for c in KINEMATIC_COLUMNS})
    ordered = samples.reset_index(drop=True).sort_values(["track_id", "frame"], kind="stable")
    order = ordered.index.to_numpy()
    row = ordered.groupby("track_id", sort=False).cumcount().to_numpy()
    features = np.empty((len(samples), len(KINEMATIC_COLUMNS)))
    features[order] = causal_features(
        ordered[["x", "y"]].to_numpy(dtype=np.float64), row, dt, window
    )
    return samples.assign(**dict(zip(KINEMATIC_COLUMNS, features.T, strict=True)))
