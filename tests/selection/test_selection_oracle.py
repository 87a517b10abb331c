"""The labeling oracle: the paper's Tianjin scenario chunks, rules on hand-made regions, the
labeling selection's heading filter."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from test_selection_instances import SIND

from ped_pipeline.selection.history import HistoryBank
from ped_pipeline.selection.oracle import (
    UNAVAILABLE,
    label_chunks,
    label_polylines,
    labeling_candidates,
)
from ped_pipeline.selection.regions import Regions, regions_from_osm
from ped_pipeline.trajectories import chunk_tracks, ingest_recordings


@pytest.mark.parametrize(
    ("scenario", "track", "chunk", "frames", "label"),
    [
        ("cross_illegal", "P18", 4, (2425, 2474), "cross_illegal"),
        ("cross_now", "P24", 3, None, "cross_now"),
        ("not_cross", "P33", 26, None, "not_cross"),
    ],
)
def test_tianjin_scenarios_with_the_old_map(scenario, track, chunk, frames, label):
    recording = f"Tianjin/scenarios/{scenario}"
    csv = SIND / recording / "Ped_smoothed_tracks.csv"
    tracks, _, _ = ingest_recordings({recording: csv.read_text})
    chunks, _ = chunk_tracks(tracks)
    regions = {"Tianjin": regions_from_osm(SIND / "Tianjin" / "mapfile-Tianjin.osm")}
    labels = label_chunks(chunks, regions).set_index("chunk_id")["label"]
    chunk_id = f"{recording}/{track}#{chunk}"
    assert labels[chunk_id] == label
    if frames:
        rows = chunks[chunks["chunk_id"] == chunk_id]["frame"]
        assert (rows.min(), rows.max()) == frames


def _square_regions() -> Regions:
    """A plus-shaped toy intersection: centre (0, 0), road arms 10 m wide, one crosswalk per arm."""

    def box(x0, y0, x1, y1):
        return {
            "type": "Polygon",
            "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]],
        }

    features = [
        {
            "type": "Feature",
            "properties": {"region": "intersection"},
            "geometry": box(-5, -5, 5, 5),
        },
        {"type": "Feature", "properties": {"region": "road"}, "geometry": box(-30, -5, -9, 5)},
        {"type": "Feature", "properties": {"region": "road"}, "geometry": box(9, -5, 30, 5)},
        {"type": "Feature", "properties": {"region": "road"}, "geometry": box(-5, 9, 5, 30)},
        {"type": "Feature", "properties": {"region": "road"}, "geometry": box(-5, -30, 5, -9)},
        {
            "type": "Feature",
            "properties": {"region": "crosswalk", "arm": "W"},
            "geometry": box(-9, -5, -5, 5),
        },
        {
            "type": "Feature",
            "properties": {"region": "crosswalk", "arm": "E"},
            "geometry": box(5, -5, 9, 5),
        },
        {
            "type": "Feature",
            "properties": {"region": "crosswalk", "arm": "N"},
            "geometry": box(-5, 5, 5, 9),
        },
        {
            "type": "Feature",
            "properties": {"region": "crosswalk", "arm": "S"},
            "geometry": box(-5, -9, 5, -5),
        },
        {
            "type": "Feature",
            "properties": {"region": "sidewalk"},
            "geometry": {
                "type": "MultiPolygon",
                "coordinates": [
                    box(-30, 5, -5, 30)["coordinates"],
                    box(5, 5, 30, 30)["coordinates"],
                    box(-30, -30, -5, -5)["coordinates"],
                    box(5, -30, 30, -5)["coordinates"],
                ],
            },
        },
    ]
    return Regions.from_geojson(
        {"type": "FeatureCollection", "properties": {"center": [0, 0]}, "features": features}
    )


def _line(a, b, n=50):
    return np.linspace(a, b, n)


def test_rules_on_a_toy_intersection():
    lines = np.stack(
        [
            _line((-7, -4), (-7, 4)),  # inside the W crosswalk → cross_now
            _line((10, 10), (20, 20)),  # on the NE sidewalk → not_cross
            _line((10, 10), (10, 0)),  # from the sidewalk onto the E road → cross_illegal
            _line((-7, 12), (-7, 3)),  # NW sidewalk, walking south into the W crosswalk → straight
            _line((-12, 8), (-7, 4)),  # NW corner, heading east-south-east into W → must turn south
            _line(
                (-12, -8), (-7, -4)
            ),  # SW corner, heading east-north-east into W → must turn north
            _line((-7, 3), (-7, 12)),  # from the crosswalk back to the sidewalk → not_cross
        ]
    )
    labels = label_polylines(lines, np.full(len(lines), 50), _square_regions())
    assert list(labels[:4]) == ["cross_now", "not_cross", "cross_illegal", "cross_straight"]
    # W arm, axis pointing west; NW side must turn right (south) to cross, SW side left (north)
    assert labels[4] == "cross_right" and labels[5] == "cross_left"
    assert labels[6] == "not_cross"


def test_unavailable_without_regions():
    chunks = pd.DataFrame(
        {
            "chunk_id": "Z/r/P1#0",
            "intersection": "Z",
            "recording": "Z/r",
            "track_id": "Z/r/P1",
            "chunk_index": 0,
            "step": np.arange(50),
            "frame": np.arange(50),
            "t": 0.0,
            "x": np.arange(50.0),
            "y": 0.0,
            "vx": 1.0,
            "vy": 0.0,
            "ax": 0.0,
            "ay": 0.0,
            "is_padding": False,
        }
    )
    assert label_chunks(chunks, {})["label"].tolist() == [UNAVAILABLE]


def _bank_of(headings_deg, label="cross_now"):
    rows = []
    for j, deg in enumerate(headings_deg):
        v = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
        p = np.arange(50)[:, None] * 0.1001 * v
        rows.append(
            pd.DataFrame(
                {
                    "chunk_id": f"X/r/P{j}#0",
                    "intersection": "X",
                    "recording": "X/r",
                    "track_id": f"X/r/P{j}",
                    "chunk_index": 0,
                    "step": np.arange(50),
                    "frame": np.arange(50),
                    "t": 0.0,
                    "x": p[:, 0],
                    "y": p[:, 1],
                    "vx": v[0],
                    "vy": v[1],
                    "ax": 0.0,
                    "ay": 0.0,
                    "is_padding": False,
                }
            )
        )
    chunks = pd.concat(rows, ignore_index=True)
    labels = pd.Series(label, index=chunks["chunk_id"].unique())
    return HistoryBank.from_chunks(chunks, labels=labels)


def test_labeling_heading_filter_wraps_at_pi():
    bank = _bank_of([179.0, -179.0, 90.0, 0.0])
    picked = labeling_candidates(bank, "X", np.zeros(2), "cross_now", math.radians(-178.0))
    assert sorted(bank.chunk_id[picked]) == ["X/r/P0#0", "X/r/P1#0"]
    assert len(labeling_candidates(bank, "X", np.zeros(2), "not_cross", 0.0)) == 0
    assert len(labeling_candidates(bank, "X", np.array([50.0, 50.0]), "cross_now", 0.0)) == 0
