"""A union method's answer (``selection.unions``): the JSON answer lists each set's parts with the
union's exact area and carries the schema's version; GeoJSON writes MultiPolygons for union
methods only."""

import json

import numpy as np
import pytest
import shapely
from shapely.geometry import shape

from ped_pipeline.predict.geojson import sets_geojson
from ped_pipeline.predict.result import (
    SCHEMA_VERSION,
    MethodPrediction,
    StepSet,
    answers_as_dicts,
    scaled,
)
from ped_pipeline.reachability import Zonotope
from ped_pipeline.selection.unions import SetUnion

# Two squares of side 2 overlapping in a 1 × 2 strip (union 6 m²), and a far one (4 m²).
A, B = Zonotope([1.0, 1.0], np.eye(2)), Zonotope([2.0, 1.0], np.eye(2))
FAR = Zonotope([20.0, 1.0], np.eye(2))


def answer(method: str, sets, union: bool) -> MethodPrediction:
    return MethodPrediction(
        pedestrian="p", intersection="X", method=method, status="ok", fallback_reason=None,
        clusters=(3, 5), distance=0.1, k=4, T=40, level=0.9, calibration="calibrated to 0.9",
        fold="all", sets=tuple(StepSet(k, 0.1 * k, z) for k, z in enumerate(sets, start=1)),
        union=union,
    )  # fmt: skip


def test_a_union_answer_lists_its_parts_and_the_unions_area():
    union = answer("raw_clusters", [SetUnion((A, B)), SetUnion((A, B, FAR)), A], union=True)
    plain = answer("physics", [A], union=False)
    full, box = json.loads(json.dumps(answers_as_dicts([union, plain])))
    assert full["schema_version"] == box["schema_version"] == SCHEMA_VERSION == 2
    assert (full["union"], box["union"]) == (True, False)
    first, second, fallback = full["sets"]
    assert first["area"] == pytest.approx(6.0, rel=1e-12)  # 4 + 4 − 2
    assert second["area"] == pytest.approx(10.0, rel=1e-12)  # and the far square
    assert fallback["area"] == pytest.approx(4.0) and len(fallback["parts"]) == 1
    assert [p["center"] for p in first["parts"]] == [[1.0, 1.0], [2.0, 1.0]]
    for part, z in zip(first["parts"], (A, B), strict=True):
        assert part["area"] == pytest.approx(4.0)
        np.testing.assert_allclose(part["vertices"], z.vertices(), atol=1e-12)
    # a plain method's sets keep their format
    assert set(box["sets"][0]) == {"step", "t", "center", "generators", "vertices", "area"}
    compact = answers_as_dicts([union], vertices=False)[0]
    assert "vertices" not in compact["sets"][0]["parts"][0]


def test_geojson_writes_multipolygons_for_union_methods_only():
    union = answer("raw_clusters", [SetUnion((A, B)), SetUnion((A, FAR)), B], union=True)
    plain = answer("physics", [A, B], union=False)
    features = sets_geojson([union, plain])["features"]
    kinds = [f["geometry"]["type"] for f in features]
    assert kinds == ["MultiPolygon"] * 3 + ["Polygon"] * 2
    # the geometry is the union itself (overlap merged: one polygon; apart: two)
    merged, apart, single = (shape(f["geometry"]) for f in features[:3])
    assert len(merged.geoms) == 1 and merged.area == pytest.approx(6.0)
    assert len(apart.geoms) == 2 and apart.area == pytest.approx(8.0)
    assert single.equals(shapely.box(1, 0, 3, 2))
    ring = np.asarray(features[0]["geometry"]["coordinates"][0][0])
    assert shapely.LinearRing(ring).is_ccw  # exterior counter-clockwise, as RFC 7946 asks
    assert features[0]["properties"]["area"] == pytest.approx(6.0)


def test_a_calibrated_union_scales_each_part_about_its_own_centre():
    lam = np.array([2.0])
    grown = scaled(SetUnion((A, B)), lam, 1)
    assert [z.center.tolist() for z in grown.parts] == [[1.0, 1.0], [2.0, 1.0]]
    assert grown.area() == pytest.approx(5 * 4)  # [-1, 3]² ∪ [0, 4] × [-1, 3]
