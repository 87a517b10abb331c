"""Acceptance of the protocol: the physics bound on the SinD sample, 10-fold CV."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from test_selection_instances import sind_sample

from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.instances import build_instances, instance_arrays
from ped_pipeline.selection.methods import methods as method_table
from ped_pipeline.selection.physics import (
    calibrate_a_max,
    physics_bound,
    required_a_max,
)
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.selection.summary import summarise

# The reference implementations live in benchmarks/ (docs/reachability.md).
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from reference_reachability import physics_set  # noqa: E402


def _cv(methods, **physics):
    tracks, chunks, split = sind_sample()
    settings = SelectionSettings.from_params(
        {
            "methods": methods,
            "cv_folds": 10,
            "intersections": ["Changchun", "Chongqing"],
            "n_jobs": 1,
            "progress": False,
            "physics": physics,
        }
    )
    return run_methods(
        build_instances(tracks),
        chunks,
        split,
        None,
        settings=settings,
        options=ReachabilityOptions(),
        methods=method_table(),
    )


# docs/method.md §8 at the default causal v₀ (SinD's own vx, vy: 382 and 369, tests/reachability)
@pytest.mark.parametrize(("a_max", "inside", "area"), [(0.5, 383, 167.363), (0.25, 365, 51.271)])
def test_physics_bound_acceptance(a_max, inside, area):
    results = _cv(["physics"], a_max=a_max)
    assert len(results) == 386 and results["instance_id"].is_unique
    assert results["fold"].nunique() == 10
    assert int(results["included_final"].sum()) == inside
    assert round(results["final_area"].mean(), 3) == area
    summary = summarise(results, 0.1001).iloc[0]
    assert summary["inclusion_4.8s"] == pytest.approx(inside / 386)
    assert summary["served_share"] == 1.0


def test_physics_set_area_is_exact():
    t = 48 * 0.1001
    h = 0.25 * t * t  # a_max = 0.5
    assert physics_set(48, 0.5).area() == pytest.approx(4 * (0.45 + 1.4 * h + h * h))


def test_required_a_max_is_the_containment_threshold():
    rng = np.random.default_rng(0)
    offsets = rng.normal(0, 3, size=(200, 2))
    t = 48 * 0.1001
    need = required_a_max(offsets, t)
    for a, d in zip(need[:20], offsets[:20], strict=True):
        assert physics_set(48, a * (1 + 1e-6)).contains(d)
        assert a == 0 or not physics_set(48, a * (1 - 1e-3)).contains(d)


def test_a_max_auto_reaches_the_target_on_its_calibration_set():
    tracks, _, split = sind_sample()
    val = split.loc[split["split"] == "validation", "track_id"]
    p0, v0, truth = instance_arrays(build_instances(tracks, val))
    a = calibrate_a_max(p0, v0, truth[:, -1], 0.95)
    inside, _ = physics_bound(p0, v0, truth, a)
    assert inside[:, -1].mean() >= 0.95
    smaller, _ = physics_bound(p0, v0, truth, a * 0.98)
    assert smaller[:, -1].mean() < 0.95
    results = _cv(["physics"], a_max="auto", target=0.95)
    assert results["a_max"].nunique() > 1  # one calibration per fold, without the fold's tracks
