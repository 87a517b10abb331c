"""Which clock do SinD's traffic-light files run on? Evidence from the pedestrians (docs/data.md).

    python benchmarks/sind_light_key.py

For each recording of the SinD sample with a light file (Changchun, Chongqing; Tianjin's scenario
tracks are too few), every pedestrian sample moving (≥ 0.5 m/s) on a crosswalk: the share of them
during that crosswalk's green, with the lights read on the tracks' clock by ``timestamp(ms)`` and by
``RawFrameID`` / 3 × dt, and for every further shift of −150 … 150 s (1 s steps) of the timestamp
clock; beside it the share of the recording's time that the light is green (what a clock that
does not align would give). Crosswalks, light columns and regions are the ``sind`` environment's
(``context.signals``, ``intersections``); for Changchun, whose file holds two vehicle lights, both
assignments of the lights to the crosswalk pairs are scored. Writes
benchmarks/results/sind_light_key.json (and stdout).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from ped_pipeline.selection.regions import intersection_regions  # noqa: E402
from ped_pipeline.trajectories.context import (  # noqa: E402
    ContextMap,
    ContextSettings,
    crosswalk_signal,
    light_file_of,
    light_times,
)

SIND = ROOT / "data" / "sind" / "01_raw"
DT = 0.1001
MOVING = 0.5  # m/s: a sample walking over the crosswalk, not standing on it
SHIFTS = np.arange(-150.0, 150.5, 1.0)
RECORDINGS = {"Changchun/changchun_pudong_507_009": "Changchun", "Chongqing/6_22_NR_1": "Chongqing"}


def green_shares(table, governing, tracks, crosswalk_of, times_by_key):
    """Share of the moving crosswalk samples during their crosswalk's green, per key and shift."""
    t = tracks["t"].to_numpy()
    out = {}
    for key, times in times_by_key.items():
        hits = np.zeros(len(SHIFTS) if key == "timestamp" else 1)
        for arm, lights in governing.items():
            rows = crosswalk_of == arm
            signal = crosswalk_signal(table, tuple(lights), times, key)
            shifts = SHIFTS if key == "timestamp" else [0.0]
            hits += [np.sum(signal.at(t[rows] - s)[0] == "green") for s in shifts]
        out[key] = hits / np.sum(crosswalk_of != "")
    return out


def main() -> None:
    conf = yaml.safe_load((ROOT / "conf" / "sind" / "parameters_data_processing.yml").read_text())
    settings = ContextSettings.from_params(conf["context"])
    regions = intersection_regions(conf["intersections"], SIND, project_root=ROOT)
    result = {}
    for recording, intersection in RECORDINGS.items():
        tracks = pd.read_csv(SIND / recording / "Ped_smoothed_tracks.csv")
        tracks["t"] = tracks["timestamp_ms"] / 1000
        tracks = tracks[np.hypot(tracks["vx"], tracks["vy"]) >= MOVING]
        place = ContextMap.from_geojson(regions[intersection])
        xy = tracks[["x", "y"]].to_numpy()
        _, arm, _ = place.locate(xy, np.zeros_like(xy), np.zeros(len(xy), bool), 0.0)
        crosswalk_of = np.where(arm == "unknown", "", arm)
        file, _ = light_file_of(recording, SIND, settings)
        table = pd.read_csv(file)
        times = {k: light_times(table, k, DT, str(file)) for k in ("timestamp", "raw_frame")}
        layouts = {"context.signals": settings.signals[intersection]}
        if intersection == "Changchun":  # the other assignment of the two lights
            swap = {"Vehicle Traffic light 1": "Vehicle Traffic light 2"}
            swap |= {v: k for k, v in swap.items()}
            layouts["lights swapped"] = {
                a: [swap[c] for c in cols] for a, cols in settings.signals[intersection].items()
            }
        result[recording] = {"moving_crosswalk_samples": int(np.sum(crosswalk_of != ""))}
        for name, governing in layouts.items():
            shares = green_shares(table, governing, tracks, crosswalk_of, times)
            stamp = shares["timestamp"]
            best = int(np.argmax(stamp))
            # Shifts by a whole signal cycle (70–80 s) align nearly as well: the local best.
            local = np.abs(SHIFTS) <= 30
            local_best = int(np.flatnonzero(local)[np.argmax(stamp[local])])
            column = next(iter(governing.values()))[0]
            green = table[column].to_numpy()[:-1] == 1
            green_time = float(
                np.sum(np.diff(times["timestamp"])[green]) / np.ptp(times["timestamp"])
            )
            result[recording][name] = {
                "green_share_timestamp": round(float(stamp[SHIFTS == 0][0]), 3),
                "green_share_raw_frame": round(float(shares["raw_frame"][0]), 3),
                "raw_frame_minus_timestamp_s": round(
                    float(np.median(times["raw_frame"] - times["timestamp"])), 2
                ),
                "best_shift_s": float(SHIFTS[best]),
                "green_share_best_shift": round(float(stamp[best]), 3),
                "best_shift_within_30s": float(SHIFTS[local_best]),
                "green_share_best_within_30s": round(float(stamp[local_best]), 3),
                "green_share_within_10s": {
                    f"{s:+.0f}": round(float(v), 3)
                    for s, v in zip(SHIFTS, stamp, strict=True)
                    if abs(s) <= 10 and s % 5 == 0
                },
                f"green_time_share_{column}": round(green_time, 3),
            }
    text = json.dumps(result, indent=1)
    sys.stdout.write(text + "\n")
    out = ROOT / "benchmarks" / "results" / "sind_light_key.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(text + "\n")


if __name__ == "__main__":
    main()
