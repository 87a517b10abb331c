"""The figures are drawn from hand-made results and written as PNG."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ped_pipeline.evaluation.figures import (
    inclusion_per_step,
    inclusion_vs_area,
    inclusion_vs_horizon,
    scenario_figure,
)
from ped_pipeline.evaluation.scenarios import InstanceSets, PredictedSets

# The reference implementations live in benchmarks/ (docs/reachability.md).
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from reference_reachability import physics_set  # noqa: E402

DT = 0.1001


def _results() -> pd.DataFrame:
    inside = [True] * 30 + [False] * 18
    return pd.DataFrame(
        {
            "instance_id": ["a", "b", "a", "b"],
            "method": ["baseline", "baseline", "raw_clusters", "raw_clusters"],
            "inclusion_per_step": [[True] * 48, inside, inside, [False] * 48],
        }
    )


def _save(figure: Figure, path: Path) -> None:
    assert isinstance(figure, Figure)
    figure.savefig(path)
    assert path.stat().st_size > 10_000


def test_inclusion_figures(tmp_path: Path):
    results = _results()
    share = inclusion_per_step(results, "baseline")
    assert share[0] == 1.0 and share[-1] == 0.5 and len(share) == 48
    _save(inclusion_vs_horizon(results, ["baseline", "raw_clusters"], DT), tmp_path / "h.png")
    points = pd.DataFrame(
        {
            "method": ["baseline", "raw_clusters", "baseline"],
            "setting": ["defaults", "defaults", "paper"],
            "inclusion": [0.6, 0.7, 0.8],
            "mean_final_area": [200.0, 120.0, 900.0],
        }
    )
    curve = pd.DataFrame(
        {"a_max": [0.25, 0.5], "inclusion": [0.95, 0.99], "mean_final_area": [51, 167]}
    )
    _save(inclusion_vs_area(points, curve), tmp_path / "a.png")


def test_scenario_figure_with_regions_and_an_empty_panel(tmp_path: Path):
    past = np.column_stack([np.linspace(-5, 0, 50), np.zeros(50)])
    future = np.column_stack([np.linspace(0.1, 5, 48), np.zeros(48)])
    sets = [physics_set(k, 0.5, dt=DT, p0=past[-1], v0=np.array([1.0, 0.0])) for k in range(49)]
    item = InstanceSets("i", "A/r/P1#0", "A", "cross_now", past, future)
    item.methods["physics"] = PredictedSets("ok", sets, sets[-1].area(), True)
    item.methods["baseline"] = PredictedSets("fallback_physics:no_data", sets, 1.0, False)
    regions = {
        "A": {
            "type": "FeatureCollection",
            "properties": {"center": [0, 0]},
            "features": [
                {
                    "type": "Feature",
                    "properties": {"region": "crosswalk", "arm": "N"},
                    "geometry": {
                        "type": "Polygon",
                        "coordinates": [[[-2, -2], [2, -2], [2, 2], [-2, 2], [-2, -2]]],
                    },
                }
            ],
        }
    }
    figure = scenario_figure(
        [("A: cross_now", item), ("A: not_cross", None)],
        regions,
        ["baseline", "physics"],
        DT,
    )
    _save(figure, tmp_path / "s.png")
    _save(scenario_figure([], {}, ["physics"], DT, title="nothing here"), tmp_path / "e.png")
