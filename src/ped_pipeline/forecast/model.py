"""A learned centre: the displacement of each future step from p₀, forecast from the observed
window only (docs/method.md, "Learned centre").

Features and targets live in the pedestrian's heading frame, θ = the direction of the causal
velocity (the backward difference of the last ``heading_rows`` observed positions, no sample after
p₀), so one model serves every walking direction. Features: the observed positions ``lags`` rows
before p₀ relative to p₀ (turned by −θ), the causal speed and its square. Targets: the
displacement of steps 1 … S from p₀ (turned by −θ) less constant velocity at the causal speed, so
a ridge regression (standardised features) learns a correction to constant velocity and its
penalty shrinks towards it. The forecast, turned back by θ, is the centre of the
``learned_centre`` sets. A forecast clips each feature to the range the fit saw, so a window
unlike any in the history (a tracking glitch at 5 m/s) gets a bounded correction, not a linear
extrapolation.

Only positions are used: the fit sees observed windows and what followed them in the history
bank (:func:`fit_forecast`), a forecast sees the observed window alone (:meth:`Forecast.predict`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import Field
from sklearn.linear_model import Ridge
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler

from ped_pipeline.constants import DT
from ped_pipeline.parameter_model import section

# Rows before p₀ whose positions are features: recent rows carry the speed and its change, the
# older ones the curvature and the time walking or standing (the window is 50 rows, 5 s).
LAGS = (1, 2, 4, 8, 16, 32, 49)
# Chosen on SinD, fitted on the train tracks and scored on the validation tracks' instances among
# 1, 10, 100, 300, 1000, 3000: its ADE and FDE each within 0.2 % of the best (100's and 1000's)
# (benchmarks/sind_learned_centre.py; docs/calibration.md, "Learned centre").
RIDGE_ALPHA = 300.0
HEADING_ROWS = 8  # rows of the causal velocity that sets the frame (as reachability.v0_rows)


@section("reachability.learned_centre")
class LearnedCentreSettings:
    """``reachability.learned_centre``: the forecast whose path centres the ``learned_centre``
    sets (fitted per fold on the history bank's chunks and what followed them)."""

    alpha: Annotated[float, Field(gt=0, description="ridge penalty on standardised features")] = (
        RIDGE_ALPHA
    )
    lags: Annotated[
        tuple[int, ...],
        Field(description="observed rows before p0 whose positions (from p0) are features"),
    ] = LAGS
    heading_rows: Annotated[
        int, Field(ge=1, description="rows of the causal velocity that sets the heading frame")
    ] = HEADING_ROWS


def _heading_frame(
    past: np.ndarray, rows: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """cos θ, sin θ (N,) of the causal velocity's direction, and its speed (N,); θ = 0 where
    the pedestrian did not move over those rows."""
    if not 1 <= rows < past.shape[1]:
        raise ValueError(
            f"reachability.learned_centre.heading_rows must be in [1, {past.shape[1] - 1}], "
            f"got {rows}"
        )
    velocity = (past[:, -1] - past[:, -1 - rows]) / (rows * dt)
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    moving = speed > 0
    safe = np.where(moving, speed, 1.0)
    cos = np.where(moving, velocity[:, 0] / safe, 1.0)
    sin = np.where(moving, velocity[:, 1] / safe, 0.0)
    return cos, sin, speed


def _turn(xy: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Vectors (N, ..., 2) turned by the angle whose cosine and sine are (N,)."""
    c = cos.reshape(-1, *([1] * (xy.ndim - 2)))
    s = sin.reshape(-1, *([1] * (xy.ndim - 2)))
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1)


def _features(
    past: np.ndarray, settings: LearnedCentreSettings, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Features (N, F) of observed windows ``past`` (N, L, 2), the frame's cos θ, sin θ and the
    causal speed (N,)."""
    if max(settings.lags) >= past.shape[1] or min(settings.lags) < 1:
        raise ValueError(
            f"reachability.learned_centre.lags must be in [1, {past.shape[1] - 1}] (the observed "
            f"window has {past.shape[1]} rows), got {settings.lags}"
        )
    cos, sin, speed = _heading_frame(past, settings.heading_rows, dt)
    # The frame's own row is no feature: its offset is (−speed·rows·dt, 0) by construction.
    lags = [lag for lag in settings.lags if lag != settings.heading_rows]
    back = past[:, [-1 - lag for lag in lags]] - past[:, -1:]  # (N, lags, 2)
    turned = _turn(back, cos, -sin)
    features = np.column_stack([turned.reshape(len(past), -1), speed, speed * speed])
    return features, cos, sin, speed


def _constant_velocity(speed: np.ndarray, steps: int, dt: float) -> np.ndarray:
    """Constant velocity in the heading frame: (speed·k·dt, 0) for k = 1 … steps, (N, steps, 2)."""
    along = speed[:, None] * (np.arange(1, steps + 1) * dt)[None, :]
    return np.stack([along, np.zeros_like(along)], axis=-1)


@dataclass(frozen=True)
class Forecast:
    """A fitted forecast: :meth:`predict` gives the displacement of steps 1 … ``steps`` from p₀."""

    model: Pipeline
    low: np.ndarray  # (F,) the fit's smallest and largest value of each feature
    high: np.ndarray
    settings: LearnedCentreSettings
    steps: int
    dt: float
    fitted_on: int  # windows the fit used

    def predict(self, past: np.ndarray) -> np.ndarray:
        """Displacement (N, steps, 2) from p₀ (the last row) of observed positions (N, L, 2)."""
        past = np.asarray(past, dtype=np.float64)
        if len(past) == 0:
            return np.zeros((0, self.steps, 2))
        features, cos, sin, speed = _features(past, self.settings, self.dt)
        # a window unlike any in the fit gets the correction of the nearest seen one (a linear
        # model extrapolates without bound); constant velocity keeps its own speed
        features = np.clip(features, self.low, self.high)
        correction = self.model.predict(features).reshape(len(past), self.steps, 2)
        return _turn(_constant_velocity(speed, self.steps, self.dt) + correction, cos, sin)


def fit_forecast(
    past: np.ndarray,
    future: np.ndarray,
    settings: LearnedCentreSettings | None = None,
    dt: float = DT,
) -> Forecast:
    """The one fit: observed positions ``past`` (M, L, 2), p₀ the last row, and the positions
    ``future`` (M, S, 2) of the S steps after p₀, of history windows (never of an evaluated
    track). Windows with a non-finite value are left out."""
    settings = settings or LearnedCentreSettings()
    past = np.asarray(past, dtype=np.float64)
    future = np.asarray(future, dtype=np.float64)
    if past.ndim != 3 or future.ndim != 3 or len(past) != len(future):
        raise ValueError(
            f"fit_forecast needs past (M, L, 2) and future (M, S, 2), got {past.shape} and "
            f"{future.shape}"
        )
    finite = np.isfinite(past).all(axis=(1, 2)) & np.isfinite(future).all(axis=(1, 2))
    past, future = past[finite], future[finite]
    if len(past) < 2:
        raise ValueError(
            f"learned_centre needs at least 2 history windows with a future to fit, got {len(past)}"
        )
    features, cos, sin, speed = _features(past, settings, dt)
    turned = _turn(future - past[:, -1:], cos, -sin)
    targets = (turned - _constant_velocity(speed, future.shape[1], dt)).reshape(len(past), -1)
    model = make_pipeline(StandardScaler(), Ridge(alpha=settings.alpha)).fit(features, targets)
    low, high = features.min(axis=0), features.max(axis=0)
    return Forecast(model, low, high, settings, future.shape[1], dt, len(past))
