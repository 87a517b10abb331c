"""The learned centre's forecast (ped_pipeline.forecast) on walkers whose truth is a known curve."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ped_pipeline.forecast import LearnedCentreSettings, fit_forecast
from ped_pipeline.trajectories import DT

OBSERVED, STEPS = 50, 48
# Nearly unpenalised: on noise-free arcs the correction to constant velocity is exactly learnable.
EXACT = LearnedCentreSettings(alpha=1e-6)


def _arcs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` walkers on circles (speed 0.8–1.6 m/s, turn rate ±0.25 rad/s, any heading and place):
    their observed positions (n, 50, 2) and the 48 positions after p₀ (n, 48, 2)."""
    rng = np.random.default_rng(seed)
    speed = rng.uniform(0.8, 1.6, n)
    turn = rng.uniform(-0.25, 0.25, n)
    start = rng.uniform(-np.pi, np.pi, n)
    t = np.arange(OBSERVED + STEPS) * DT
    angle = start[:, None] + turn[:, None] * t[None, :]
    # position = ∫ speed·(cos, sin)(angle) dt, exactly
    x = speed[:, None] * (np.sin(angle) - np.sin(start)[:, None]) / turn[:, None]
    y = -speed[:, None] * (np.cos(angle) - np.cos(start)[:, None]) / turn[:, None]
    xy = np.stack([x, y], axis=-1) + rng.uniform(-20, 20, (n, 1, 2))
    return xy[:, :OBSERVED], xy[:, OBSERVED:]


def _ade(predicted: np.ndarray, truth: np.ndarray) -> float:
    return float(np.linalg.norm(predicted - truth, axis=-1).mean())


def test_the_forecast_follows_a_curve_constant_velocity_misses():
    past, future = _arcs(200, seed=1)
    forecast = fit_forecast(past, future, EXACT)
    new_past, new_future = _arcs(50, seed=2)
    learned = new_past[:, -1:] + forecast.predict(new_past)
    v0 = (new_past[:, -1] - new_past[:, -2]) / DT  # the last step's velocity
    constant = new_past[:, -1:] + v0[:, None, :] * (np.arange(1, STEPS + 1) * DT)[None, :, None]
    assert _ade(constant, new_future) > 0.3  # the arcs bend away from the tangent
    assert _ade(learned, new_future) < 0.1 * _ade(constant, new_future)


def test_the_forecast_turns_and_moves_with_the_walker():
    """In the heading frame, a walker turned by φ and moved has its forecast turned by φ."""
    past, future = _arcs(100, seed=3)
    forecast = fit_forecast(past, future)
    phi = 0.7
    turn = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    moved = past @ turn.T + np.array([3.0, -5.0])
    assert np.allclose(forecast.predict(moved), forecast.predict(past) @ turn.T, atol=1e-9)


def test_a_window_unlike_any_in_the_fit_gets_the_correction_at_the_fits_edge():
    """Straight walkers at 10× and 20× the fastest fitted speed lie beyond the fit's range in every
    feature: both get the correction of the range's edge (no linear extrapolation), on top of
    constant velocity at their own speed."""
    past, future = _arcs(100, seed=5)
    forecast = fit_forecast(past, future)
    t = np.arange(OBSERVED) * DT
    ahead = np.arange(1, STEPS + 1) * DT
    corrections = []
    for factor in (10.0, 20.0):
        speed = 1.6 * factor
        walker = np.stack([speed * t, np.zeros_like(t)], axis=-1)[None]
        constant = np.stack([speed * ahead, np.zeros_like(ahead)], axis=-1)
        corrections.append(forecast.predict(walker)[0] - constant)
    assert np.allclose(corrections[0], corrections[1], atol=1e-9)


def test_a_standing_walker_is_forecast_in_the_world_frame_and_rows_are_checked():
    past, future = _arcs(30, seed=4)
    forecast = fit_forecast(past, future)
    standing = np.zeros((1, OBSERVED, 2))
    assert np.isfinite(forecast.predict(standing)).all()
    with pytest.raises(ValueError, match="lags must be in"):
        fit_forecast(past[:, -10:], future)
    with pytest.raises(ValueError, match="at least 2 history windows"):
        fit_forecast(past[:1], future[:1])
    with pytest.raises(ValueError, match="alpha"):
        LearnedCentreSettings(alpha=0.0)
