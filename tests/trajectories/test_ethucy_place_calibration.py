"""The run's calibration read per place (the ETH/UCY scenes' table), on hand-made gauges and λ."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ped_pipeline.evaluation.place_calibration import calibration_by_place, place_markdown


def _rows() -> pd.DataFrame:
    """Two places, each its own fold; two tracks each; methods physics and raw_clusters; 2 steps."""
    rows = []
    for fold, place in enumerate(["eth", "hotel"]):
        for track, (g_physics, g_method) in enumerate([(0.5, 0.2), (1.5, 3.0)]):
            for method, gauge, area in (
                ("physics", g_physics, 10.0),
                ("raw_clusters", g_method, 2.0),
            ):
                rows.append(
                    {
                        "instance_id": f"{place}/{track}#0",
                        "track_id": f"{place}/{track}",
                        "intersection": place,
                        "fold": fold,
                        "method": method,
                        "gauge_per_step": [0.1, gauge],
                        "area_per_step": [1.0, area],
                    }
                )
    return pd.DataFrame(rows)


def _lambdas() -> pd.DataFrame:
    """λ = 1 for fold 0 (eth), 2 for fold 1 (hotel), every method, level and step."""
    return pd.DataFrame(
        [
            {"method": m, "level": q, "step": s, "fold": f, "n": 2, "rank": 2, "lambda": lam}
            for m in ("physics", "raw_clusters")
            for q in (0.9, 0.95)
            for s in (1, 2)
            for f, lam in (("0", 1.0), ("1", 2.0))
        ]
    )


def test_each_place_takes_its_folds_lambda():
    table = calibration_by_place(_rows(), _lambdas(), [0.9], 2, per_fold=True, resamples=50)
    by = table.set_index(["place", "method"])
    # eth, λ = 1: physics covers the track with gauge 0.5 (not 1.5), raw_clusters 0.2 (not 3.0).
    assert by.loc[("eth", "physics"), "coverage"] == 0.5
    assert by.loc[("eth", "raw_clusters"), "coverage"] == 0.5
    # hotel, λ = 2: physics covers both (0.5, 1.5), raw_clusters only 0.2.
    assert by.loc[("hotel", "physics"), "coverage"] == 1.0
    assert by.loc[("hotel", "raw_clusters"), "coverage"] == 0.5
    # Area λ²·area: eth 10 and 2 m², hotel 40 and 8 m²; the ratio to physics 0.2 at both.
    np.testing.assert_allclose(by["mean_area"].to_numpy(), [10.0, 2.0, 40.0, 8.0])
    np.testing.assert_allclose(by["area_ratio_to_physics"].to_numpy(), [1.0, 0.2, 1.0, 0.2])
    assert (by["instances"] == 2).all() and (by["tracks"] == 2).all()
    # Resampling two tracks, one covered: the coverage runs from 0 to 1; both covered: always 1.
    assert by.loc[("eth", "physics"), ["coverage_low", "coverage_high"]].tolist() == [0.0, 1.0]
    assert by.loc[("hotel", "physics"), ["coverage_low", "coverage_high"]].tolist() == [1.0, 1.0]
    assert "| hotel | raw_clusters | 2 / 2 | 50.0 [0.0, 100.0]; 0.20 |" in place_markdown(table)


def test_nothing_calibrated_gives_an_empty_table():
    empty = _lambdas().iloc[:0]
    assert calibration_by_place(_rows(), empty, [0.9], 2, per_fold=True).empty
    assert "nothing calibrated" in place_markdown(
        calibration_by_place(_rows(), empty, [0.9], 2, per_fold=True)
    )
