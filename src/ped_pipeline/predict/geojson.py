"""Reachable sets as a GeoJSON FeatureCollection of polygons (docs/predict.md, "GeoJSON").

One feature per pedestrian × method × step, its ring the zonotope's vertices in order
(:meth:`~ped_pipeline.reachability.Zonotope.vertices`, counter-clockwise, closed), in the input's
coordinates (the tracks' metres). A degenerate set (a segment or a point: no area) is a
LineString or a Point, so that every geometry stays valid GeoJSON. A union method's set
(``MethodPrediction.union``) is always a MultiPolygon: the union of its parts (overlaps merged,
holes kept), one polygon or more; empty where no part has area.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import mapping
from shapely.geometry.polygon import orient

from ped_pipeline.selection.unions import SetUnion

from .result import MethodPrediction, StepSet


def _geometry(vertices: Sequence[Sequence[float]]) -> dict[str, Any]:
    points = [[float(x), float(y)] for x, y in vertices]
    if len(points) >= 3:
        return {"type": "Polygon", "coordinates": [[*points, points[0]]]}
    if len(points) == 2:
        return {"type": "LineString", "coordinates": points}
    return {"type": "Point", "coordinates": points[0]}


def _multipolygon(step: StepSet) -> dict[str, Any]:
    """A union method's set as a GeoJSON MultiPolygon (a fallback's single zonotope included)."""
    union = step.zonotope if isinstance(step.zonotope, SetUnion) else SetUnion(step.parts)
    geometry = union.geometry()
    polygons = [] if geometry.is_empty else shapely.get_parts(geometry)
    polygonal = [p for p in polygons if isinstance(p, shapely.Polygon)]
    return {
        "type": "MultiPolygon",
        # exterior rings counter-clockwise (RFC 7946 §3.1.6), as the zonotopes' polygons
        "coordinates": [mapping(orient(p))["coordinates"] for p in polygonal],
    }


def sets_geojson(predictions: Iterable[MethodPrediction]) -> dict[str, Any]:
    """The FeatureCollection of every set of ``predictions``.

    Properties of each feature: ``pedestrian``, ``method``, ``step`` (k = 1 … 48), ``t`` (s after
    the last observed sample), ``level`` (null: uncalibrated), ``area`` (m²), plus ``status``,
    ``calibration``, ``fold`` (of the λ table) and ``new_intersection``; a union method's
    features are MultiPolygons (``area``: the union's).
    """
    features = [
        {
            "type": "Feature",
            "geometry": _multipolygon(s) if p.union else _geometry(s.vertices),
            "properties": {
                "pedestrian": p.pedestrian,
                "method": p.method,
                "step": s.step,
                "t": s.t,
                "level": p.level,
                "area": s.area,
                "status": p.status,
                "calibration": p.calibration,
                "fold": p.fold,
                "new_intersection": p.new_intersection,
            },
        }
        for p in predictions
        for s in p.sets
    ]
    return {"type": "FeatureCollection", "features": features}


def write_geojson(predictions: Iterable[MethodPrediction], path: str | Path) -> Path:
    """Write :func:`sets_geojson` to ``path`` (folders created)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(sets_geojson(predictions)))
    return out
