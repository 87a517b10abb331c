"""Lag and noise of the causal velocities and accelerations on the SinD sample (docs/data.md).

    python benchmarks/sind_causal_kinematics.py [--windows 3 5 7 9 11]

Every pedestrian track of the sample's ``Ped_smoothed_tracks.csv`` files is read by the project's
ingest with ``kinematics: dataset`` (SinD's own vx … ay), then its velocities and accelerations are
recomputed from the positions by ``trajectories.kinematics`` (the ``causal`` default) for each
window. Per window, over the rows with a full window behind them (x and y pooled): the RMS
difference from SinD's vx, vy and ax, ay; the RMS error of the velocity as a forecast of the mean
velocity over the next 1 s, (p[t+10] − p[t]) / (10 dt), beside SinD's velocity (which looks
ahead) and a centred slope of the same window (which looks (W − 1)/2 rows ahead); the lag and the
noise gain of the filter (velocity noise per metre of white position noise). JSON to
benchmarks/results/sind_causal_kinematics.json (and stdout).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from ped_pipeline.constants import DT
from ped_pipeline.trajectories import IngestSettings, ingest_recordings
from ped_pipeline.trajectories.kinematics import slope_weights, with_causal_kinematics

ROOT = Path(__file__).resolve().parents[1]
SIND = ROOT / "data" / "sind" / "01_raw"
AHEAD = 10  # rows of the forecast target (1 s)


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--windows", type=int, nargs="+", default=[3, 5, 7, 9, 11])
    args = parser.parse_args()
    recordings = {
        p.parent.relative_to(SIND).as_posix(): p.read_text
        for p in sorted(SIND.rglob("Ped_smoothed_tracks.csv"))
    }
    tracks, _, _ = ingest_recordings(recordings, IngestSettings(kinematics="dataset"))
    tracks = tracks.sort_values(["track_id", "frame"], ignore_index=True)
    by_track = tracks.groupby("track_id", sort=False)
    row = by_track.cumcount().to_numpy()
    position = tracks[["x", "y"]].to_numpy()
    future = (by_track[["x", "y"]].shift(-AHEAD).to_numpy() - position) / (AHEAD * DT)
    published = tracks[["vx", "vy", "ax", "ay"]].to_numpy()
    result = {"rows": len(tracks), "tracks": int(tracks["track_id"].nunique()), "windows": {}}
    for window in args.windows:
        causal = with_causal_kinematics(tracks, DT, window)[["vx", "vy", "ax", "ay"]].to_numpy()
        # A centred slope of the same window: the causal one read (W − 1)/2 rows later.
        half = (window - 1) // 2
        shifted = pd.DataFrame(causal[:, :2]).groupby(tracks["track_id"].to_numpy()).shift(-half)
        centred = shifted.to_numpy()
        used = (row >= 2 * window - 1) & np.isfinite(future).all(axis=1)
        used &= np.isfinite(centred).all(axis=1)
        weights = slope_weights(window, DT)[window]
        result["windows"][window] = {
            "lag_velocity_s": round(half * DT, 4),
            "lag_acceleration_s": round(2 * half * DT, 4),
            "velocity_noise_gain_per_s": round(float(np.sqrt(weights @ weights)), 3),
            "rms_vs_sind_velocity": rms(causal[used, :2] - published[used, :2]),
            "rms_vs_sind_acceleration": rms(causal[used, 2:] - published[used, 2:]),
            "forecast_rms_causal": rms(causal[used, :2] - future[used]),
            "forecast_rms_centred_same_window": rms(centred[used] - future[used]),
            "forecast_rms_sind_velocity": rms(published[used, :2] - future[used]),
            "rows_used": int(used.sum()),
        }
    out = ROOT / "benchmarks" / "results" / "sind_causal_kinematics.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    sys.stdout.write(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
