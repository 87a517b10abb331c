"""Map regions of an intersection for the labeling oracle (docs/method.md §5, §8).

One GeoJSON FeatureCollection per intersection, in the intersection's ground frame (metres, the
tracks' frame). Every feature is a Polygon or MultiPolygon with ``properties.region`` ∈
{crosswalk, sidewalk, road, intersection, gap}; crosswalks also carry ``properties.arm`` ∈
{N, E, S, W}. The collection's ``properties.center`` = [x, y] is the intersection centre.

Sources, in order of precedence (:func:`intersection_regions`):

1. a regions file (hand-authored in ``conf/<env>/regions/``, or the demo's), validated by
   :func:`validate_regions`;
2. the intersection's lanelet2 map (:func:`regions_from_osm`): SinD's old Tianjin map names its
   lanelets ``…:<arm>_crosswalk``, ``…:inter`` and ``…:gap``; other lanelet2 maps mark crosswalks
   as ``zebra`` ways (pairs of parallel lines) and name gap lanelets ``…:gap``. Latitude and
   longitude become metres by the UTM projection (pyproj) of the zone of longitude 0 about (0, 0),
   the projection SinD's tools use;
3. none: the labeling method is then unavailable at that intersection.
"""

from __future__ import annotations

import json
import logging
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from pyproj import Transformer
from shapely.geometry import MultiPolygon, Polygon, mapping, shape

logger = logging.getLogger(__name__)

REGION_TYPES = ("crosswalk", "sidewalk", "road", "intersection", "gap")
ARMS = ("N", "E", "S", "W")
SIDEWALK_WIDTH = 8.0  # m, band around the carriageway taken as sidewalk (reference code's value)
CROSSWALK_MARGIN = 1.5  # m, crosswalks of a map widened into the road: people walk beside the marks


class RegionsError(ValueError):
    """A regions file or map that does not follow the schema of docs/method.md §8 (names the problem)."""


# ---------------------------------------------------------------------------------- schema
def validate_regions(collection: Any, source: str = "regions") -> dict:
    """Check a FeatureCollection against the regions schema; return it (as a plain dict).

    Raises:
        RegionsError: naming ``source``, the feature index and what is wrong.
    """
    if not isinstance(collection, Mapping) or collection.get("type") != "FeatureCollection":
        raise RegionsError(
            f"{source}: expected a GeoJSON FeatureCollection (type 'FeatureCollection')"
        )
    props = collection.get("properties") or {}
    center = props.get("center")
    if (
        not isinstance(center, list | tuple)
        or len(center) != 2
        or not all(isinstance(v, int | float) and math.isfinite(v) for v in center)
    ):
        raise RegionsError(
            f"{source}: properties.center must be [x, y] (metres, the tracks' frame), got {center!r}"
        )
    features = collection.get("features")
    if not isinstance(features, list) or not features:
        raise RegionsError(f"{source}: 'features' must be a non-empty list")
    for i, feature in enumerate(features):
        where = f"{source}: feature {i}"
        if not isinstance(feature, Mapping) or feature.get("type") != "Feature":
            raise RegionsError(f"{where}: expected a GeoJSON Feature")
        geometry = feature.get("geometry") or {}
        if geometry.get("type") not in ("Polygon", "MultiPolygon"):
            raise RegionsError(
                f"{where}: geometry must be a Polygon or MultiPolygon, got {geometry.get('type')!r}"
            )
        fprops = feature.get("properties") or {}
        region = fprops.get("region")
        if region not in REGION_TYPES:
            raise RegionsError(
                f"{where}: properties.region must be one of {REGION_TYPES}, got {region!r}"
            )
        if region == "crosswalk" and fprops.get("arm") not in ARMS:
            raise RegionsError(
                f"{where}: a crosswalk needs properties.arm in {ARMS}, got {fprops.get('arm')!r}"
            )
        try:
            geom = shape(geometry)
        except (ValueError, TypeError, AttributeError, IndexError) as exc:
            raise RegionsError(f"{where}: unreadable coordinates ({exc})") from exc
        if geom.is_empty or not geom.is_valid:
            reason = shapely.is_valid_reason(geom) if not geom.is_empty else "empty"
            raise RegionsError(f"{where}: invalid {region} polygon ({reason})")
    if not any((f.get("properties") or {}).get("region") == "crosswalk" for f in features):
        raise RegionsError(f"{source}: no crosswalk feature: the oracle needs at least one")
    return json.loads(json.dumps(collection))


def load_regions(path: str | Path) -> dict:
    """Read and validate a regions GeoJSON file."""
    path = Path(path)
    try:
        collection = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RegionsError(f"{path}: not valid JSON ({exc})") from exc
    return validate_regions(collection, str(path))


# ---------------------------------------------------------------------------------- regions object
@dataclass(frozen=True)
class Regions:
    """Union geometry per region type, crosswalks per arm, and the centre (shapely 2 objects).

    ``outside`` = (road ∪ intersection ∪ gap) − crosswalks: where walking is crossing illegally.
    """

    crosswalk: Any
    sidewalk: Any
    outside: Any
    arms: dict[str, Any]
    center: np.ndarray

    @classmethod
    def from_geojson(cls, collection: Mapping) -> Regions:
        """Build from a validated FeatureCollection."""
        parts: dict[str, list] = {r: [] for r in REGION_TYPES}
        arms: dict[str, list] = {}
        for feature in collection["features"]:
            geom = shape(feature["geometry"])
            region = feature["properties"]["region"]
            parts[region].append(geom)
            if region == "crosswalk":
                arms.setdefault(feature["properties"]["arm"], []).append(geom)

        def union(geoms: list) -> Any:
            g = shapely.union_all(geoms) if geoms else Polygon()
            shapely.prepare(g)
            return g

        crosswalk = union(parts["crosswalk"])
        road = shapely.union_all(parts["road"] + parts["intersection"] + parts["gap"])
        outside = shapely.difference(road, crosswalk) if not road.is_empty else Polygon()
        shapely.prepare(outside)
        center = np.asarray(collection["properties"]["center"], dtype=np.float64)
        return cls(
            crosswalk=crosswalk,
            sidewalk=union(parts["sidewalk"]),
            outside=outside,
            arms={arm: union(g) for arm, g in sorted(arms.items())},
            center=center,
        )


def feature_collection(
    geometries: Mapping[str, Any],
    crosswalk_arms: Mapping[str, Any],
    center: np.ndarray,
    source: str,
) -> dict:
    """Regions as a FeatureCollection: one feature per non-empty region type, one per crosswalk arm."""
    features = []
    for arm, geom in crosswalk_arms.items():
        if not geom.is_empty:
            features.append(_feature(geom, {"region": "crosswalk", "arm": arm}))
    for region in ("sidewalk", "road", "intersection", "gap"):
        geom = geometries.get(region)
        if geom is not None and not geom.is_empty:
            features.append(_feature(geom, {"region": region}))
    collection = {
        "type": "FeatureCollection",
        "properties": {"center": [round(float(c), 3) for c in center], "source": source},
        "features": features,
    }
    return validate_regions(collection, source)


def _feature(geom: Any, properties: dict) -> dict:
    geom = shapely.set_precision(shapely.make_valid(geom), 1e-3)
    polys = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and not g.is_empty]
    geom = polys[0] if len(polys) == 1 else MultiPolygon(polys)
    return {"type": "Feature", "properties": properties, "geometry": mapping(geom)}


# ---------------------------------------------------------------------------------- maps
def project_latlon(
    lat: np.ndarray, lon: np.ndarray, origin: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """Lat/lon (degrees, WGS 84) → local metres (x east, y north) about ``origin``: the UTM
    projection of the origin's zone (pyproj), shifted so that the origin is (0, 0)."""
    lat0, lon0 = origin
    zone = math.floor((lon0 + 180.0) / 6) + 1
    # WGS 84 / UTM zone N (north): the same easting and northing south of the equator, negative.
    utm = Transformer.from_crs("EPSG:4326", f"EPSG:{32600 + zone}", always_xy=True)
    x, y = utm.transform(np.asarray(lon, float), np.asarray(lat, float))
    x0, y0 = utm.transform(lon0, lat0)
    return np.column_stack([np.asarray(x) - x0, np.asarray(y) - y0])


@dataclass(frozen=True)
class OsmMap:
    """Nodes (projected to metres), ways and relations of a lanelet2 ``.osm`` file."""

    nodes: dict[str, np.ndarray]
    ways: dict[str, tuple[list[str], dict[str, str]]]
    relations: dict[str, tuple[list[tuple[str, str, str]], dict[str, str]]]

    @classmethod
    def read(cls, path: str | Path) -> OsmMap:
        root = ET.parse(path).getroot()
        ids, lats, lons = [], [], []
        for node in root.iter("node"):
            ids.append(node.get("id"))
            lats.append(float(node.get("lat")))
            lons.append(float(node.get("lon")))
        xy = project_latlon(np.array(lats), np.array(lons))
        nodes = dict(zip(ids, xy, strict=True))
        ways = {
            w.get("id"): (
                [nd.get("ref") for nd in w.iter("nd")],
                {t.get("k"): t.get("v") for t in w.iter("tag")},
            )
            for w in root.iter("way")
        }
        relations = {
            r.get("id"): (
                [(m.get("type"), m.get("ref"), m.get("role")) for m in r.iter("member")],
                {t.get("k"): t.get("v") for t in r.iter("tag")},
            )
            for r in root.iter("relation")
        }
        return cls(nodes, ways, relations)

    def way_coords(self, way_id: str) -> np.ndarray:
        return np.array([self.nodes[n] for n in self.ways[way_id][0]])

    def lanelets(self) -> list[tuple[str, Polygon]]:
        """(name, polygon) of every lanelet: left bound followed by the reversed right bound."""
        out = []
        for members, tags in self.relations.values():
            if tags.get("type") != "lanelet":
                continue
            left = [ref for kind, ref, role in members if kind == "way" and role == "left"]
            right = [ref for kind, ref, role in members if kind == "way" and role == "right"]
            if not left or not right or left[0] not in self.ways or right[0] not in self.ways:
                continue
            a, b = self.way_coords(left[0]), self.way_coords(right[0])
            # Bounds may run in opposite directions; pick the orientation that gives a ring.
            if np.linalg.norm(a[0] - b[0]) > np.linalg.norm(a[0] - b[-1]):
                b = b[::-1]
            poly = shapely.make_valid(Polygon(np.vstack([a, b[::-1]])))
            out.append((tags.get("name", ""), poly))
        return out


_CROSSWALK_NAME = re.compile(r":([NESW])_crosswalk$")


def regions_from_osm(
    path: str | Path,
    sidewalk_width: float = SIDEWALK_WIDTH,
    crosswalk_margin: float = CROSSWALK_MARGIN,
    crosswalks: Mapping[str, Any] | None = None,
) -> dict | None:
    """Regions of a lanelet2 map, or None when the map has no crosswalk information.

    Lanelets become road; ``…:inter`` lanelets the intersection, ``…:gap`` lanelets gaps,
    ``…:<arm>_crosswalk`` lanelets crosswalks of that arm (old Tianjin map). Otherwise each pair
    of nearly parallel ``zebra`` ways bounds one crosswalk, whose arm is the compass direction of
    its centroid from the centre. Intersection: the connecting lanelets (``…_to_…``) that are not
    crosswalk or gap. Sidewalk: the band of ``sidewalk_width`` around the carriageway, cut to its
    minimum rotated rectangle (as the reference code). Crosswalks are widened by
    ``crosswalk_margin`` into the carriageway (never into the sidewalk) and take precedence over
    road, intersection and gap. Centre: the centroid of intersection ∪ crosswalks.

    ``crosswalks`` ({arm: [[x, y], …]}) replaces the map's crosswalk information by hand-drawn
    polygons (used to author the regions of a map without crosswalks; not widened).
    """
    osm = OsmMap.read(path)
    lanelets = osm.lanelets()
    if not lanelets:
        return None
    named_crosswalks: dict[str, list] = {}
    inter, gap, road = [], [], []
    for name, poly in lanelets:
        road.append(poly)
        match = _CROSSWALK_NAME.search(name)
        if match:
            named_crosswalks.setdefault(match.group(1), []).append(poly)
        elif name.endswith(":inter") or "_to_" in name.lower():
            inter.append(poly)
        elif name.endswith(":gap"):
            gap.append(poly)
    carriageway = shapely.union_all(road)
    if crosswalks:
        arms = {arm: Polygon(coords) for arm, coords in crosswalks.items()}
        crosswalk_margin = 0.0
        intersection = shapely.union_all(inter)
        carriageway = shapely.union_all([carriageway, *arms.values()])
    elif named_crosswalks:
        arms = {arm: shapely.union_all(p) for arm, p in named_crosswalks.items()}
        intersection = shapely.union_all(inter)
    else:
        zebras = _zebra_crosswalks(osm)
        if not zebras:
            return None
        intersection = shapely.difference(shapely.union_all(inter), shapely.union_all(zebras))
        center = np.array(intersection.centroid.coords[0]) if not intersection.is_empty else None
        center = center if center is not None else np.array(carriageway.centroid.coords[0])
        arms = {}
        for z in zebras:
            d = np.array(z.centroid.coords[0]) - center
            arm = _compass(d)
            arms[arm] = shapely.union_all([arms[arm], z]) if arm in arms else z
        carriageway = shapely.union_all([carriageway, *zebras])
    if crosswalk_margin > 0:
        arms = {
            a: shapely.intersection(
                shapely.buffer(g, crosswalk_margin, join_style="mitre"), carriageway
            )
            | g
            for a, g in arms.items()
        }
    crosswalk = shapely.union_all(list(arms.values()))
    intersection = shapely.difference(intersection, crosswalk)
    center = np.array(shapely.union_all([intersection, crosswalk]).centroid.coords[0])
    gap_geom = shapely.difference(shapely.union_all(gap), crosswalk) if gap else Polygon()
    road_geom = shapely.difference(
        carriageway, shapely.union_all([crosswalk, intersection, gap_geom])
    )
    frame = shapely.buffer(carriageway.minimum_rotated_rectangle, -0.2)
    sidewalk = shapely.intersection(
        shapely.difference(
            shapely.buffer(carriageway, sidewalk_width), shapely.union_all([carriageway, crosswalk])
        ),
        frame,
    )
    return feature_collection(
        {"sidewalk": sidewalk, "road": road_geom, "intersection": intersection, "gap": gap_geom},
        arms,
        center,
        source=str(path),
    )


def _compass(d: np.ndarray) -> str:
    """N, E, S or W: the compass direction of vector d (x east, y north)."""
    angle = math.degrees(math.atan2(d[1], d[0]))
    return (
        "E"
        if -45 <= angle < 45
        else "N"
        if 45 <= angle < 135
        else "S"
        if -135 <= angle < -45
        else "W"
    )


def _zebra_crosswalks(osm: OsmMap, max_width: float = 8.0) -> list[Polygon]:
    """Crosswalk polygons from ``zebra`` ways: each way paired with its nearest parallel partner."""
    lines = [
        shapely.LineString(osm.way_coords(w))
        for w, (_, tags) in osm.ways.items()
        if tags.get("type") == "zebra" and len(osm.ways[w][0]) >= 2
    ]
    used: set[int] = set()
    polygons = []
    for i, a in enumerate(lines):
        if i in used:
            continue
        best, best_d = None, max_width
        for j in range(i + 1, len(lines)):
            if j in used:
                continue
            b = lines[j]
            d = a.centroid.distance(b.centroid)
            if d < best_d and _parallel(a, b):
                best, best_d = j, d
        if best is None:
            continue
        used.update({i, best})
        pa, pb = np.array(a.coords), np.array(lines[best].coords)
        if np.linalg.norm(pa[0] - pb[0]) > np.linalg.norm(pa[0] - pb[-1]):
            pb = pb[::-1]
        polygons.append(shapely.make_valid(Polygon(np.vstack([pa, pb[::-1]]))))
    return polygons


def _parallel(a: Any, b: Any, tol_deg: float = 20.0) -> bool:
    da = np.subtract(a.coords[-1], a.coords[0])
    db = np.subtract(b.coords[-1], b.coords[0])
    cos = abs(da @ db) / (np.linalg.norm(da) * np.linalg.norm(db) + 1e-12)
    return cos > math.cos(math.radians(tol_deg))


# ---------------------------------------------------------------------------------- per intersection
def _resolve(path: str, base: Path) -> Path:
    p = Path(path)
    return p if p.is_absolute() else base / p


def intersection_regions(
    intersections: Mapping[str, Mapping] | None,
    raw_dir: str | Path,
    project_root: str | Path = ".",
    sidewalk_width: float = SIDEWALK_WIDTH,
    crosswalk_margin: float = CROSSWALK_MARGIN,
) -> dict[str, dict]:
    """Regions of every configured intersection: ``{name: FeatureCollection}``.

    ``intersections`` is the top-level parameter ``{name: {map: <relative to raw_dir or absolute>,
    regions: <relative to the project root or absolute>}}``. A regions file that exists wins over
    the map; a map without crosswalk information, or neither, leaves the intersection out (the
    labeling method is then unavailable there; logged once).
    """
    out: dict[str, dict] = {}
    for name, given in (intersections or {}).items():
        entry = given or {}
        regions_path = entry.get("regions")
        map_path = entry.get("map")
        if regions_path and _resolve(regions_path, Path(project_root)).is_file():
            out[name] = load_regions(_resolve(regions_path, Path(project_root)))
            logger.info("regions of %s: %s", name, regions_path)
            continue
        if map_path and _resolve(map_path, Path(raw_dir)).is_file():
            collection = regions_from_osm(
                _resolve(map_path, Path(raw_dir)), sidewalk_width, crosswalk_margin
            )
            if collection is not None:
                out[name] = collection
                logger.info("regions of %s: derived from map %s", name, map_path)
                continue
        logger.warning(
            "no regions for intersection %s (regions=%s, map=%s): labeling unavailable there",
            name,
            regions_path,
            map_path,
        )
    return out


REGION_COLORS = {
    "crosswalk": "tab:green",
    "sidewalk": "khaki",
    "road": "tab:gray",
    "intersection": "tab:red",
    "gap": "tab:blue",
}


def plot_regions(ax: Any, collection: Mapping, tracks: Any = None, title: str = "") -> Any:
    """Overlay of regions (coloured by type, crosswalk arms labelled, centre starred) and, when
    given, tracks (a DataFrame with track_id, x, y) on a matplotlib axes: the check of a regions
    file or map projection against the data."""
    for feature in collection["features"]:
        geom = shape(feature["geometry"])
        region = feature["properties"]["region"]
        for poly in getattr(geom, "geoms", [geom]):
            ax.fill(*poly.exterior.xy, color=REGION_COLORS[region], alpha=0.35, lw=0)
        if region == "crosswalk":
            ax.annotate(
                feature["properties"]["arm"], geom.centroid.coords[0], ha="center", fontsize=12
            )
    if tracks is not None:
        for _, track in tracks.groupby("track_id", sort=False):
            ax.plot(track["x"], track["y"], lw=0.5, color="black", alpha=0.6)
        pad = 8.0
        ax.set_xlim(tracks["x"].min() - pad, tracks["x"].max() + pad)
        ax.set_ylim(tracks["y"].min() - pad, tracks["y"].max() + pad)
    ax.plot(*collection["properties"]["center"], marker="*", color="k", ms=14)
    for region, color in REGION_COLORS.items():
        ax.fill([], [], color=color, alpha=0.35, label=region)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    return ax
