"""The physics bound calibrated on the SinD sample, for each v₀ estimator and frame (docs/calibration.md).

    python benchmarks/sind_physics_calibrated.py [--a-max 0.5] [--folds 10]

The 386 instances of Changchun and Chongqing, folds by track as ``reachability.cv_folds`` deals
them (seed 42); the physics bound's gauges per step, cross-conformal λ per fold, and the summary
at 4.8 s for levels 0.90 / 0.95 / 0.99 (coverage and mean calibrated area with 90 % intervals
from resampling tracks, re-calibrated on each resample) for v₀ measured and causal (backward differences over 1 … 10 rows),
world-axis and heading frames (the chunk's heading, or v₀'s direction). The area ratios are to
the default bound (measured v₀, world axes), paired on the same resamples. Writes
benchmarks/results/sind_physics_calibrated.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "selection"))

from test_selection_instances import sind_sample  # noqa: E402

from ped_pipeline.evaluation.bootstrap import calibration_summary  # noqa: E402
from ped_pipeline.selection.history import MIN_HEADING_SPEED, heading  # noqa: E402
from ped_pipeline.selection.instances import (  # noqa: E402
    assign_folds,
    build_instances,
    instance_arrays,
)
from ped_pipeline.selection.physics import causal_velocity, physics_gauge  # noqa: E402

DT = 0.1001
LEVELS = (0.90, 0.95, 0.99)
STEP = 48  # 4.8 s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--a-max", type=float, default=0.5)
    parser.add_argument("--folds", type=int, default=10)
    args = parser.parse_args()
    tracks, chunks, split = sind_sample()
    pool = split[split["intersection"].isin(["Changchun", "Chongqing"])]
    folds = assign_folds(pool["track_id"], args.folds, 42)
    instances = build_instances(tracks, folds.index)
    p0, v0_measured, truth = instance_arrays(instances)
    past = (
        chunks[chunks["chunk_id"].isin(instances["chunk_id"])]
        .sort_values(["track_id", "chunk_index", "step"])
        .set_index("chunk_id")
    )
    values = np.stack(
        [past.loc[c, ["x", "y", "vx", "vy"]].to_numpy() for c in instances["chunk_id"]]
    )
    own_heading = heading(values)
    estimators = {"measured": v0_measured}
    for rows in (1, 2, 3, 5, 8, 10):
        estimators[f"causal_{rows}"] = causal_velocity(values[:, :, :2], rows, DT)
    tables = []
    for v0_name, v0 in estimators.items():
        speed = np.hypot(v0[:, 0], v0[:, 1])
        v0_heading = np.where(speed >= MIN_HEADING_SPEED, np.arctan2(v0[:, 1], v0[:, 0]), np.nan)
        frames = {"axis": None, "heading_of_chunk": own_heading, "heading_of_v0": v0_heading}
        for frame_name, angle in frames.items():
            frame = "axis" if angle is None else "heading"
            gauge, area = physics_gauge(p0, v0, truth, args.a_max, frame=frame, heading=angle)
            area = np.broadcast_to(area, gauge.shape)
            variant = f"{v0_name}/{frame_name}"
            tables.append(
                pd.DataFrame(
                    {
                        "instance_id": instances["instance_id"],
                        "track_id": instances["track_id"],
                        "fold": folds.reindex(instances["track_id"]).to_numpy(),
                        # the default bound is the reference of the area ratios
                        "method": "physics" if variant == "measured/axis" else variant,
                        "step": STEP,
                        "gauge": gauge[:, STEP - 1],
                        "area": area[:, STEP - 1],
                    }
                )
            )
    summary = calibration_summary(pd.concat(tables, ignore_index=True), LEVELS)
    results = [
        {
            "variant": "measured/axis" if r["method"] == "physics" else r["method"],
            "level": r["level"],
            "n": r["n"],
            "coverage": round(r["coverage"], 4),
            "coverage_interval": [round(r["coverage_low"], 4), round(r["coverage_high"], 4)],
            "mean_area": round(r["mean_area"], 2),
            "mean_area_interval": [round(r["mean_area_low"], 2), round(r["mean_area_high"], 2)],
            "median_area": round(r["median_area"], 2),
            "ratio_to_measured_axis": round(r["area_ratio_to_physics"], 3),
            "ratio_interval": [round(r["area_ratio_low"], 3), round(r["area_ratio_high"], 3)],
        }
        for r in summary.to_dict("records")
    ]
    out = ROOT / "benchmarks" / "results" / "sind_physics_calibrated.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1))
    table = pd.DataFrame(results)
    sys.stdout.write(
        table.pivot_table(index="variant", columns="level", values="mean_area").to_string()
        + "\n\n"
        + table.pivot_table(index="variant", columns="level", values="coverage").to_string()
        + "\n"
    )


if __name__ == "__main__":
    main()
