"""The causal filter (trajectories.kinematics) against values derived independently of it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.trajectories.kinematics import (
    causal_features,
    causal_slope,
    with_causal_kinematics,
)

DT = 0.1001
WINDOW = 7


def features(x: np.ndarray, y: np.ndarray | None = None, window: int = WINDOW) -> np.ndarray:
    y = np.zeros_like(x) if y is None else y
    return causal_features(np.c_[x, y], np.arange(len(x)), DT, window)


def test_a_straight_walk_has_its_exact_velocity_from_row_1_and_no_acceleration():
    t = np.arange(40) * DT
    got = features(3.0 + 1.3 * t, -2.0 - 0.4 * t)
    assert (got[0] == 0).all()  # one position: no motion known (docs/data.md, "Kinematics")
    np.testing.assert_allclose(got[1:, :2], [[1.3, -0.4]] * 39, atol=1e-9)
    np.testing.assert_allclose(got[:, 2:], 0.0, atol=1e-8)


def test_every_row_is_the_least_squares_slope_of_the_rows_up_to_it():
    x = np.random.default_rng(3).normal(size=30).cumsum()
    got = features(x)
    t = np.arange(30) * DT
    velocity = np.zeros(30)
    for r in range(1, 30):
        used = slice(max(0, r - WINDOW + 1), r + 1)
        velocity[r] = np.polyfit(t[used], x[used], 1)[0]
    acceleration = np.zeros(30)
    for r in range(2, 30):
        used = slice(max(1, r - WINDOW + 1), r + 1)  # row 0's v = 0 is no measurement
        acceleration[r] = np.polyfit(t[used], velocity[used], 1)[0]
    np.testing.assert_allclose(got[:, 0], velocity, atol=1e-9)
    np.testing.assert_allclose(got[:, 2], acceleration, atol=1e-7)


def test_a_step_gets_no_response_before_it():
    x = np.where(np.arange(30) >= 12, 1.0, 0.0)
    got = features(x)
    assert (got[:12] == 0).all()  # not a rounding residue: exactly 0
    # the velocity sees the step while a row before it is in its window
    assert got[12, 0] > 0 and got[12 + WINDOW - 2, 0] > 0 and got[12 + WINDOW - 1, 0] == 0


def test_constant_acceleration_lags_by_the_documented_rows():
    t = np.arange(40) * DT
    a = 0.8
    got = features(1.0 * t + 0.5 * a * t**2)
    rows = np.arange(WINDOW, 40)
    # v of (W − 1)/2 rows earlier, a exact once the velocities have a full window behind them
    np.testing.assert_allclose(got[rows, 0], 1.0 + a * t[rows - (WINDOW - 1) // 2], atol=1e-9)
    np.testing.assert_allclose(got[2 * WINDOW - 1 :, 2], a, atol=1e-7)


def test_standing_far_from_the_origin_is_exactly_still():
    got = features(np.full(20, 4.5e6), np.full(20, -3.1e6))
    assert (got == 0).all()


def test_tracks_in_a_table_are_filtered_apart_and_keep_their_row_order():
    rng = np.random.default_rng(7)
    one = pd.DataFrame({"track_id": "A", "frame": np.arange(15), "x": rng.normal(size=15)})
    two = pd.DataFrame({"track_id": "B", "frame": np.arange(5, 25), "x": rng.normal(size=20)})
    table = pd.concat([one, two]).assign(y=0.0).sample(frac=1.0, random_state=1)
    got = with_causal_kinematics(table, DT, WINDOW)
    assert got.index.equals(table.index) and (got["x"] == table["x"]).all()
    for part in (one, two):
        mine = got[got["track_id"] == part["track_id"].iloc[0]].sort_values("frame")
        np.testing.assert_array_equal(
            mine[["vx", "vy", "ax", "ay"]], features(part["x"].to_numpy())
        )


@pytest.mark.parametrize("window", [2, 3, 11])
def test_rows_before_first_are_not_used(window):
    values = np.r_[100.0, np.arange(1.0, 10.0)][:, None]
    slope = causal_slope(values, np.arange(10), DT, window, first=1)
    assert slope[1, 0] == 0  # one usable row
    np.testing.assert_allclose(slope[2:, 0], 1 / DT)
