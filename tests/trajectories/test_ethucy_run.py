"""``kedro run --env=ethucy`` on synthetic files in ETH/UCY's raw format (one real session)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytestmark = pytest.mark.integration  # a real kedro run

FILES = (
    "biwi_eth",
    "biwi_hotel",
    "students001",
    "students003",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
    "uni_examples",
)


def _write_files(folder: Path) -> None:
    """Four pedestrians per file, each walking straight at its own constant velocity for 24
    rows (9.6 s): one instance each (rows 0–7 observed, 8–19 predicted)."""
    folder.mkdir(parents=True)
    for n, name in enumerate(FILES):
        lines = []
        for ped in range(1, 5):
            velocity = np.array([np.cos(ped + n), np.sin(ped + n)]) * (0.8 + 0.1 * ped)
            start = np.array([2.0 * ped, 1.0 + n])
            for row in range(24):
                x, y = start + velocity * 0.4 * row
                lines.append(f"{10 * (row + 3 * ped)}\t{ped}.0\t{x:.6f}\t{y:.6f}")
        (folder / f"{name}.txt").write_text("\n".join(lines) + "\n")


def test_the_ethucy_environment_runs_leave_one_scene_out(project_copy, run_kedro):
    raw = project_copy / "ethucy_raw"
    _write_files(raw)
    run_kedro(
        project_copy,
        "run",
        "--env=ethucy",
        "--pipelines=data_processing,reachability",
        f"--params=raw_dir={raw},reachability.methods=[physics],reachability.n_jobs=1,"
        "calibration.resamples=20",
    )
    report = project_copy / "data" / "ethucy" / "08_reporting"
    errors = pd.read_csv(report / "displacement_errors.csv")
    assert errors["place"].tolist() == ["eth", "hotel", "univ", "zara1", "zara2", "mean of places"]
    assert errors["instances"].tolist() == [4, 4, 8, 4, 4, 24]
    # Straight walkers at constant velocity: the causal v₀ forecasts them exactly.
    np.testing.assert_allclose(errors[["ade", "fde"]].to_numpy(), 0.0, atol=1e-3)
    places = pd.read_csv(report / "calibration_by_place.csv")
    assert sorted(places["place"].unique()) == ["eth", "hotel", "univ", "zara1", "zara2"]
    assert set(places["step"]) == {12}
