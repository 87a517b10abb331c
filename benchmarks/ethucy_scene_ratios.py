"""Per scene of a finished ``kedro run --env=ethucy``: every method's calibrated coverage and mean
area at 4.8 s, and its area ÷ the calibrated box's with a 90 % interval (docs/ethucy.md).

    python benchmarks/ethucy_scene_ratios.py [--data data/ethucy] [--resamples 1000]

Reads the run's ``07_model_output/reachable_sets.parquet`` (the out-of-fold sets of
leave-one-scene-out) and ``calibration.parquet`` (each fold's λ from the other scenes) and applies
them as the run's ``calibration_by_place`` does (:func:`ped_pipeline.evaluation.calibration.
apply_calibration`, each instance its fold's λ). The ratio is paired: the method's and the box's
calibrated areas on the same instances; its interval resamples the scene's base tracks (λ fixed,
seed 42), as the coverage interval of ``calibration_by_place`` does. Writes
benchmarks/results/ethucy_scene_ratios.json and a Markdown table (stdout).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from ped_pipeline.evaluation.calibration import apply_calibration, gauge_table

ROOT = Path(__file__).resolve().parents[1]
BOX = "physics"
INTERVAL = 0.90


def scene_table(
    reachable_sets: pd.DataFrame, lambdas: pd.DataFrame, levels: list[float], resamples: int
) -> pd.DataFrame:
    """One row per scene × method × level at the last step: n, tracks, coverage [interval],
    mean area, ratio to the box [interval]."""
    gauges = gauge_table(reachable_sets)
    step = int(gauges["step"].max())
    gauges = gauges[gauges["step"] == step]
    wanted = lambdas[(lambdas["step"] == step) & lambdas["level"].round(6).isin(levels)]
    rows = apply_calibration(gauges, wanted, per_fold=True)
    place = reachable_sets.drop_duplicates("instance_id").set_index("instance_id")["intersection"]
    rows["place"] = place.reindex(rows["instance_id"]).to_numpy()
    rng = np.random.default_rng(42)
    tail = (1 - INTERVAL) / 2
    out = []
    for (scene, level), group in rows.groupby(["place", "level"], sort=True):
        box = group[group["method"] == BOX].set_index("instance_id")
        tracks = pd.Index(sorted(box["base_track"].unique()))
        counts = rng.multinomial(len(tracks), np.full(len(tracks), 1 / len(tracks)), resamples)
        box_area = box.groupby("base_track")["calibrated_area"].sum().reindex(tracks).to_numpy()
        for method, rows_m in group.groupby("method", sort=True):
            per_track = rows_m.groupby("base_track").agg(
                covered=("covered", "sum"), n=("covered", "size"), area=("calibrated_area", "sum")
            )
            per_track = per_track.reindex(tracks)
            coverage = (counts @ per_track["covered"].to_numpy()) / (
                counts @ per_track["n"].to_numpy()
            )
            ratio = (counts @ per_track["area"].to_numpy()) / (counts @ box_area)
            out.append(
                {
                    "scene": scene,
                    "method": method,
                    "level": float(level),
                    "step": step,
                    "instances": len(rows_m),
                    "tracks": len(tracks),
                    "coverage": float(rows_m["covered"].mean()),
                    "coverage_low": float(np.quantile(coverage, tail)),
                    "coverage_high": float(np.quantile(coverage, 1 - tail)),
                    "mean_area": float(rows_m["calibrated_area"].mean()),
                    "ratio_to_box": float(per_track["area"].sum() / box_area.sum()),
                    "ratio_low": float(np.quantile(ratio, tail)),
                    "ratio_high": float(np.quantile(ratio, 1 - tail)),
                }
            )
    return pd.DataFrame(out)


def markdown(table: pd.DataFrame) -> str:
    levels = sorted(table["level"].unique())
    head = " | ".join(f"{q:.0%}" for q in levels)
    lines = [f"| scene | method | n (tracks) | {head} |", "|---|---|---|" + "---|" * len(levels)]
    for (scene, method), group in table.groupby(["scene", "method"], sort=True):
        cells = []
        for q in levels:
            r = group[group["level"] == q].iloc[0]
            size = (
                f"{r['mean_area']:.1f} m²"
                if method == BOX
                else f"{r['ratio_to_box']:.2f}× [{r['ratio_low']:.2f}, {r['ratio_high']:.2f}]"
            )
            cells.append(
                f"{100 * r['coverage']:.1f} [{100 * r['coverage_low']:.1f}, "
                f"{100 * r['coverage_high']:.1f}]; {size}"
            )
        first = group.iloc[0]
        lines.append(
            f"| {scene} | {method} | {first['instances']:,} ({first['tracks']}) | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=ROOT / "data" / "ethucy")
    parser.add_argument("--levels", type=float, nargs="+", default=[0.90, 0.95])
    parser.add_argument("--resamples", type=int, default=1000)
    args = parser.parse_args()
    output = args.data / "07_model_output"
    table = scene_table(
        pd.read_parquet(output / "reachable_sets.parquet"),
        pd.read_parquet(output / "calibration.parquet"),
        [round(q, 6) for q in args.levels],
        args.resamples,
    )
    out = ROOT / "benchmarks" / "results" / "ethucy_scene_ratios.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(table.to_dict("records"), indent=2) + "\n")
    sys.stdout.write(markdown(table))


if __name__ == "__main__":
    main()
