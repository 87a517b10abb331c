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


# Extreme nodes of the SinD maps (lat, lon) and their metres from the hand-written Snyder series
# that project_latlon used before pyproj (derived once, then kept): pyproj's UTM agrees within
# 2e-7 m (2e-9 of the maps' extent, the series' truncation at 3° from the central meridian; the
# eastings themselves within 3e-10 relative), far below the regions' 1 mm precision grid.
SNYDER_METRES = [
    (-0.00070559793, -8.378921e-05, -9.336498055199627, -78.09752953719449),  # Changchun
    (-7.355109e-05, 0.00050982413, 56.80902791104745, -8.140833525403426),
    (-0.00013534132, -0.00086563296, -96.45639452175237, -14.979962239304557),
    (-0.00071081414, -0.00024141971, -26.901062295073643, -78.67488550119502),
    (0.0006503426, -0.00013933113, -15.525466526683886, 71.98172053969589),
    (0.0002457705, 0.00014549044, 16.21181283070473, 27.202552635867104),  # Chongqing
    (8.41105e-05, -0.00044515415, -49.60295886150561, 9.309585764001591),
    (8.73181e-05, 0.0005050603, 56.27820087847067, 9.664603460973487),
    (-0.00028480338, -5.015499e-05, -5.588701449276414, -31.52282446876112),
    (0.0005931223, 5.45689e-06, 0.6080719753517769, 65.64841047150584),
    (0.00023590738, 0.00027106005, 30.203868539247196, 26.110872458816882),  # Tianjin
    (0.00039504358, 0.00018158332, 20.233599830884486, 43.724504858239825),
    (5.954136e-05, 0.00052078921, 58.03085186687531, 6.590198659769364),
    (-9.126413e-05, 0.00016450368, 18.330430543283, -10.101363900982086),
    (5.641061e-05, -0.00023749788, -26.464083190599922, 6.243683147287231),
]


def test_projection_matches_the_former_series_on_the_sind_maps():
    lat, lon, x, y = np.array(SNYDER_METRES).T
    np.testing.assert_allclose(project_latlon(lat, lon), np.column_stack([x, y]), rtol=0, atol=5e-7)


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
