"""Regions: schema validation, derivation from the SinD maps, the hand-authored Changchun file."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from test_selection_instances import SIND, sind_sample

from ped_pipeline.selection.regions import (
    Regions,
    RegionsError,
    intersection_regions,
    load_regions,
    project_latlon,
    regions_from_osm,
    validate_regions,
)

PROJECT = Path(__file__).resolve().parents[2]
GOOD = {
    "type": "FeatureCollection",
    "properties": {"center": [0.0, 0.0]},
    "features": [
        {
            "type": "Feature",
            "properties": {"region": "crosswalk", "arm": "N"},
            "geometry": {
                "type": "Polygon",
                "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]],
            },
        }
    ],
}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: c["properties"].pop("center"), "properties.center"),
        (lambda c: c["features"][0]["properties"].update(region="lawn"), "properties.region"),
        (lambda c: c["features"][0]["properties"].pop("arm"), "properties.arm"),
        (
            lambda c: c["features"][0].update(geometry={"type": "Point", "coordinates": [0, 0]}),
            "Polygon or MultiPolygon",
        ),
        (
            lambda c: c["features"][0]["geometry"].update(
                coordinates=[[[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]]]
            ),
            "invalid",
        ),
        (lambda c: c.update(features=[]), "non-empty"),
    ],
)
def test_schema_errors_name_the_problem(change, message):
    bad = copy.deepcopy(GOOD)
    change(bad)
    with pytest.raises(RegionsError, match=message):
        validate_regions(bad, "x.geojson")


def test_projection_is_metres_about_the_origin():
    xy = project_latlon(np.array([0.0, 1e-4, 0.0]), np.array([0.0, 0.0, 1e-4]))
    np.testing.assert_allclose(xy[0], [0, 0], atol=1e-9)
    assert xy[1, 1] == pytest.approx(11.06, abs=0.01) and abs(xy[1, 0]) < 1e-3
    assert xy[2, 0] == pytest.approx(11.143, abs=0.01)


def _share_in(regions: Regions, tracks) -> float:
    xy = tracks[["x", "y"]].to_numpy()
    area = shapely.union_all([regions.crosswalk, regions.sidewalk])
    return float(shapely.contains_xy(area, xy[:, 0], xy[:, 1]).mean())


def test_chongqing_regions_from_zebra_ways_match_the_tracks():
    fc = regions_from_osm(SIND / "Chongqing" / "NR_ll2.osm")
    regions = Regions.from_geojson(fc)
    assert sorted(regions.arms) == ["E", "N", "S", "W"]
    tracks, _, _ = sind_sample()
    assert _share_in(regions, tracks[tracks["intersection"] == "Chongqing"]) > 0.7


def test_changchun_hand_authored_regions_match_the_tracks():
    assert regions_from_osm(SIND / "Changchun" / "Changchun_Pudong.osm") is None  # no crosswalks
    regions = Regions.from_geojson(
        load_regions(PROJECT / "conf" / "sind" / "regions" / "Changchun.geojson")
    )
    tracks, _, _ = sind_sample()
    assert _share_in(regions, tracks[tracks["intersection"] == "Changchun"]) > 0.8


def test_intersection_regions_precedence(tmp_path, caplog):
    (tmp_path / "r.geojson").write_text(json.dumps(GOOD))
    out = intersection_regions(
        {
            "A": {"regions": "r.geojson", "map": "Chongqing/NR_ll2.osm"},
            "B": {"map": "Chongqing/NR_ll2.osm"},
            "C": {"map": "Changchun/Changchun_Pudong.osm"},
            "D": {},
        },
        SIND,
        tmp_path,
    )
    assert out["A"]["features"] == GOOD["features"]
    assert "B" in out and "C" not in out and "D" not in out
    assert "labeling unavailable" in caplog.text
