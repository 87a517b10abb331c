"""Constant-velocity ADE / FDE on ETH/UCY under two samplings of the instances (docs/ethucy.md).

    python benchmarks/ethucy_constant_velocity.py --raw-dir <folder with the eight .txt files>

Reads the files with the project's reader (``raw_format: ethucy``, conf/ethucy's scenes and
ingest options; the forecast uses positions only, so the kinematics do not change it), then
forecasts p₀ + v₀·t with v₀ = (p₀ − p₋₁) / dt over 12 steps after 8 observed rows, per scene:
``chunks``, the pipeline's instances (stationary tracks dropped, observed windows every 8 rows
from a track's start: as ``displacement_errors`` of ``kedro run --env=ethucy``), and ``windows``,
the field's sampling (every 20-row window, stationary tracks kept). Writes both tables to
benchmarks/results/ethucy_constant_velocity.json (and stdout).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from ped_pipeline.evaluation.displacement import (
    constant_velocity,
    displacement_errors,
    displacement_table,
)
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.trajectories import IngestSettings, drop_stationary, ingest_recordings

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf" / "ethucy"
OBSERVED, PREDICTED, DT = 8, 12, 0.4


def _errors(p0, previous, truth, places, track_ids) -> pd.DataFrame:
    forecast = constant_velocity(p0, (p0 - previous) / DT, PREDICTED, DT)
    ade, fde = displacement_errors(forecast, truth)
    return displacement_table(places, track_ids, ade, fde)


def chunk_sampling(tracks: pd.DataFrame, scenes: list[str]) -> pd.DataFrame:
    """The pipeline's instances: a full chunk of 8 rows with 12 rows after it."""
    kept, _ = drop_stationary(tracks, "both", None)
    instances = build_instances(kept, None, chunk_length=OBSERVED, horizon=PREDICTED)
    instances = instances[instances["intersection"].isin(scenes)]
    ordered = kept.sort_values(["track_id", "frame"]).reset_index(drop=True)
    row_of = pd.Series(
        ordered.index, index=ordered["track_id"] + "@" + ordered["frame"].astype(str)
    )
    at = row_of.reindex(instances["track_id"] + "@" + instances["frame"].astype(str)).to_numpy()
    xy = ordered[["x", "y"]].to_numpy()
    truth = xy[at[:, None] + np.arange(1, PREDICTED + 1)]
    return _errors(
        xy[at],
        xy[at - 1],
        truth,
        instances["intersection"].to_numpy(),
        instances["track_id"].to_numpy(),
    )


def window_sampling(tracks: pd.DataFrame, scenes: list[str]) -> pd.DataFrame:
    """Every window of 20 consecutive rows of a track part (stride 1)."""
    length = OBSERVED + PREDICTED
    windows, places, ids = [], [], []
    for track_id, rows in tracks[tracks["intersection"].isin(scenes)].groupby("track_id"):
        xy = rows.sort_values("frame")[["x", "y"]].to_numpy()
        if len(xy) >= length:
            view = np.lib.stride_tricks.sliding_window_view(xy, length, axis=0)  # (W, 2, 20)
            windows.append(view.transpose(0, 2, 1))
            places += [rows["intersection"].iloc[0]] * len(view)
            ids += [track_id] * len(view)
    w = np.concatenate(windows)
    return _errors(
        w[:, OBSERVED - 1],
        w[:, OBSERVED - 2],
        w[:, OBSERVED:],
        np.array(places, dtype=object),
        np.array(ids, dtype=object),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--raw-dir", type=Path, required=True)
    args = parser.parse_args()
    data = yaml.safe_load((CONF / "parameters_data_processing.yml").read_text())
    scenes = yaml.safe_load((CONF / "parameters_reachability.yml").read_text())["reachability"][
        "intersections"
    ]
    files = {
        p.relative_to(args.raw_dir).with_suffix("").as_posix(): p.read_text
        for p in sorted(args.raw_dir.rglob("*.txt"))
    }
    tracks, _, _ = ingest_recordings(
        files,
        IngestSettings(
            raw_format="ethucy", frame_rate=data["frame_rate"], dt=data["dt"], **data["ingest"]
        ),
        intersections=data["intersections"],
        suffix=".txt",
    )
    result = {
        "chunks": chunk_sampling(tracks, scenes).to_dict("records"),
        "windows": window_sampling(tracks, scenes).to_dict("records"),
    }
    out = ROOT / "benchmarks" / "results" / "ethucy_constant_velocity.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    for name, rows in result.items():
        sys.stdout.write(f"{name}\n{pd.DataFrame(rows).round(3).to_string(index=False)}\n")


if __name__ == "__main__":
    main()
