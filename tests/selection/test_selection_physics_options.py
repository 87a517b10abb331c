"""The physics bound's gauge, heading frame and causal v₀ (docs/calibration.md)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_selection_instances import sind_sample

from ped_pipeline.evaluation.bootstrap import calibration_summary
from ped_pipeline.evaluation.calibration_report import coverage_area_figure, reference_curve
from ped_pipeline.reachability import Zonotope
from ped_pipeline.selection.instances import assign_folds, build_instances, instance_arrays
from ped_pipeline.selection.physics import (
    PAPER_X0,
    calibrate_a_max,
    causal_velocity,
    physics_gauge,
    physics_generators,
    required_a_max,
)

# The reference implementations live in benchmarks/ (docs/reachability.md).
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from reference_reachability import physics_set  # noqa: E402

DT = 0.1001
NO_X0 = np.zeros((2, 0))


def _random_instances(rng: np.random.Generator, n: int = 30, steps: int = 48):
    p0 = rng.normal(size=(n, 2))
    v0 = rng.normal(size=(n, 2))
    t = np.arange(1, steps + 1) * DT
    truth = p0[:, None] + v0[:, None] * t[None, :, None] + rng.normal(0, 1.0, size=(n, steps, 2))
    return p0, v0, truth


def test_gauge_at_most_one_is_containment_on_the_sind_sample():
    tracks, _, split = sind_sample()
    p0, v0, truth = instance_arrays(build_instances(tracks))
    gauge, area = physics_gauge(p0, v0, truth, 0.5)
    assert gauge.shape == truth.shape[:2] and area.shape == (48,)
    for k in (1, 10, 24, 48):  # contains() of the set built step by step, independently
        z = physics_set(k, 0.5)
        inside = z.contains(truth[:, k - 1] - p0 - v0 * (k * DT))
        np.testing.assert_array_equal(gauge[:, k - 1] <= 1.0, inside)
        assert area[k - 1] == pytest.approx(z.area(), rel=1e-12)


def test_heading_frame_without_a_heading_is_the_axis_frame():
    rng = np.random.default_rng(0)
    p0, v0, truth = _random_instances(rng)
    axis, area = physics_gauge(p0, v0, truth, 0.5)
    heading = np.where(np.arange(30) % 2 == 0, 0.0, np.nan)  # 0 rad, or NaN: the world axes
    turned, turned_area = physics_gauge(p0, v0, truth, 0.5, frame="heading", heading=heading)
    np.testing.assert_allclose(turned, axis, rtol=1e-12)
    np.testing.assert_allclose(turned_area, np.broadcast_to(area, (30, 48)), rtol=1e-12)
    with pytest.raises(ValueError, match="headings"):
        physics_gauge(p0, v0, truth, 0.5, frame="heading")
    with pytest.raises(ValueError, match="physics.frame"):
        physics_gauge(p0, v0, truth, 0.5, frame="north")


def test_heading_frame_by_hand():
    # No X₀: R_k is the acceleration box of half-width h = ½·a·t². A pedestrian heading 45° whose
    # truth is r along the heading: in the heading frame the box's axis (gauge r / h), in the
    # axis frame the box's diagonal direction (gauge r / (√2·h)).
    a, k, r = 0.5, 20, 0.3
    h = 0.5 * a * (k * DT) ** 2
    truth = np.zeros((1, k, 2))
    truth[0, k - 1] = r * np.array([1.0, 1.0]) / np.sqrt(2)
    zero = np.zeros((1, 2))
    turned, area = physics_gauge(
        zero, zero, truth, a, x0_generators=NO_X0, frame="heading", heading=np.array([np.pi / 4])
    )
    axis, _ = physics_gauge(zero, zero, truth, a, x0_generators=NO_X0)
    assert turned[0, k - 1] == pytest.approx(r / h)
    assert axis[0, k - 1] == pytest.approx(r / (np.sqrt(2) * h))
    assert area[0, k - 1] == pytest.approx(4 * h * h)  # a turned square
    # With the paper's X₀, the turned box changes the Minkowski sum's area: 4·Σ|det| by hand.
    g = physics_generators(k, a, heading=np.array([np.pi / 4]))[0, k - 1]
    c = s = np.sqrt(0.5)
    np.testing.assert_allclose(g[:, 3:], h * np.array([[c, -s], [s, c]]))
    np.testing.assert_allclose(g[:, :3], PAPER_X0)
    pairs = [(i, j) for i in range(5) for j in range(i)]
    by_hand = 4 * sum(abs(np.linalg.det(g[:, [i, j]])) for i, j in pairs)
    _, paper_area = physics_gauge(
        zero, zero, truth, a, frame="heading", heading=np.array([np.pi / 4])
    )
    assert paper_area[0, k - 1] == pytest.approx(by_hand)


def test_required_a_max_in_the_heading_frame_is_the_threshold():
    rng = np.random.default_rng(1)
    offsets = rng.normal(0, 3, size=(40, 2))
    heading = rng.uniform(-np.pi, np.pi, size=40)
    t = 48 * DT
    need = required_a_max(offsets, t, heading=heading)
    for a, d, theta in zip(need, offsets, heading, strict=True):
        turned = physics_generators(48, 1.0, heading=np.array([theta]))[0, -1]
        box = turned[:, 3:]  # the unit-a box at t: ½·t²·R(θ)

        def gauge(scale: float, box=box, d=d) -> float:
            return Zonotope(np.zeros(2), np.hstack([np.array(PAPER_X0), scale * box])).gauge(d)

        assert gauge(a * (1 + 1e-6)) <= 1.0
        assert a == 0 or gauge(a * (1 - 1e-3)) > 1.0
    # heading 0 is the axis frame's requirement
    np.testing.assert_allclose(
        required_a_max(offsets, t, heading=np.zeros(40)), required_a_max(offsets, t)
    )


def test_a_max_auto_in_the_heading_frame_reaches_its_target():
    rng = np.random.default_rng(2)
    p0, v0, truth = _random_instances(rng, n=200)
    heading = rng.uniform(-np.pi, np.pi, size=200)
    a = calibrate_a_max(p0, v0, truth[:, -1], 0.9, frame="heading", heading=heading)
    kw = {"frame": "heading", "heading": heading}
    gauge, _ = physics_gauge(p0, v0, truth, a, **kw)
    assert (gauge[:, -1] <= 1.0).mean() >= 0.9
    smaller, _ = physics_gauge(p0, v0, truth, a * 0.98, **kw)
    assert (smaller[:, -1] <= 1.0).mean() < 0.9


def test_causal_velocity_uses_only_the_past():
    t = np.arange(50) * DT
    line = np.stack([1.5 * t, -0.5 * t], axis=-1)  # constant velocity
    np.testing.assert_allclose(causal_velocity(line, 3, DT), [1.5, -0.5])
    parabola = np.stack([t * t, np.zeros(50)], axis=-1)  # x = t², v(T) = 2T
    big_t = t[-1]
    # (T² − (T − 3dt)²) / (3dt) = 2T − 3dt: the lag of a backward difference
    np.testing.assert_allclose(causal_velocity(parabola, 3, DT), [2 * big_t - 3 * DT, 0.0])
    batch = np.stack([line, parabola])  # (..., L, 2)
    assert causal_velocity(batch, 3, DT).shape == (2, 2)
    earlier = parabola.copy()
    earlier[:-4] += 5.0  # rows before the window do not count
    np.testing.assert_array_equal(causal_velocity(earlier, 3, DT), causal_velocity(parabola, 3, DT))
    with pytest.raises(ValueError, match="rows"):
        causal_velocity(line, 50, DT)


def test_calibrated_physics_bound_on_the_sind_sample(tmp_path):
    """Cross-conformal by track (10 folds, as cv_folds deals them): the pooled coverage at 4.8 s
    is the level within ±2 points, and 95 % needs far less area than the uncalibrated 99 % set."""
    tracks, _, split = sind_sample()
    pool = split[split["intersection"].isin(["Changchun", "Chongqing"])]
    folds = assign_folds(pool["track_id"], 10, 42)
    instances = build_instances(tracks, folds.index)
    assert len(instances) == 386
    p0, v0, truth = instance_arrays(instances)
    gauge, area = physics_gauge(p0, v0, truth, 0.5)
    table = pd.DataFrame(
        {
            "instance_id": instances["instance_id"],
            "track_id": instances["track_id"],
            "fold": folds.reindex(instances["track_id"]).to_numpy(),
            "method": "physics",
            "step": 48,
            "gauge": gauge[:, -1],
            "area": area[-1],
        }
    )
    summary = calibration_summary(table, [0.90, 0.95], resamples=200)
    for level, row in zip([0.90, 0.95], summary.itertuples(), strict=True):
        assert abs(row.coverage - level) <= 0.02
        assert row.coverage_low <= row.coverage <= row.coverage_high
    assert summary["mean_area"].iloc[1] < 0.5 * area[-1]  # 167.4 m² uncalibrated (99 %)
    curve = reference_curve(table, 48, levels=[0.8, 0.9, 0.95])
    assert curve["mean_area"].is_monotonic_increasing
    fig = coverage_area_figure(summary, curve, 48)
    fig.savefig(tmp_path / "coverage_area.png")
    assert (tmp_path / "coverage_area.png").stat().st_size > 1000
