"""Sets with two modes: a method's set at a step as the union of convex parts (docs/selection.md,
"Unions").

A union method (a cluster method with ``union: true``) computes one data-driven reachability per
part (the k nearest clusters each give their own history) and answers per step k the union
R_k = ∪_j R_k^j of the parts' zonotopes. Its metrics, exact:

* area: the area of the union of the parts' vertex polygons (shapely's overlay, so overlaps count
  once);
* gauge: the smallest s ≥ 0 with the truth in ∪_j (c_j + s·(R_k^j − c_j)), each part scaled about
  its own centre, = min_j of the parts' gauges; inclusion is gauge ≤ 1;
* calibrated by the same conformal code: λ from the gauges as for any set, but the area at λ is not
  λ²·area (each part grows about its own centre, so the overlaps change): it is the union area of
  the scaled parts (:class:`UnionTable`), computed from the parts each ``reachable_sets`` row of a
  union keeps in :data:`UNION_PARTS`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely

from ped_pipeline.reachability import ReachabilityResult, Zonotope
from ped_pipeline.reachability.zonotope import sorted_directions_batch, stack_2d, vertices_2d

if TYPE_CHECKING:
    from matplotlib.patches import PathPatch

# The reachable_sets column of a union row: per step k = 1 … S, per part, the flat list
# [c_x, c_y, d_x1 … d_xp, d_y1 … d_yp] of its centre and distinct generator directions (parallel
# generators summed: the same zonotope in p columns). Absent for plain rows (None).
UNION_PARTS = "union_parts"


@dataclass(frozen=True)
class SetUnion:
    """A set at one step as the union of convex parts (2-D zonotopes)."""

    parts: tuple[Zonotope, ...]

    @property
    def center(self) -> np.ndarray:
        """The mean of the parts' centres: the union's point forecast (its centre errors)."""
        return np.mean([z.center for z in self.parts], axis=0)

    def area(self) -> float:
        """Exact area of the union (overlaps once)."""
        return float(union_areas([self.parts])[0])

    def gauge(self, points: np.ndarray) -> np.ndarray | float:
        """Smallest common scale of the parts (each about its own centre) that reaches the
        point(s): the smallest of the parts' gauges."""
        return np.min([z.gauge(points) for z in self.parts], axis=0)

    def contains(self, points: np.ndarray) -> np.ndarray | bool:
        """Whether the point(s) lie in some part (each part's exact test)."""
        return np.any([z.contains(points) for z in self.parts], axis=0)

    def scaled(self, factor: float) -> SetUnion:
        """Every part scaled by ``factor`` about its own centre (a calibrated union)."""
        return SetUnion(
            tuple(Zonotope._trusted(z.center, factor * z.generators) for z in self.parts)
        )

    def patch(self, **kwargs: Any) -> PathPatch:
        """A ``matplotlib.patches.PathPatch`` of the union's outline (every ring of
        :meth:`geometry`, holes included); keyword arguments go to it."""
        from matplotlib.patches import PathPatch
        from matplotlib.path import Path

        polygons = shapely.get_parts(self.geometry())
        rings = [r for p in polygons for r in (p.exterior, *p.interiors) if not p.is_empty]
        if not rings:  # no part has area: an empty path
            return PathPatch(Path(np.zeros((0, 2))), **kwargs)
        path = Path.make_compound_path(*(Path(np.asarray(r.coords), closed=True) for r in rings))
        return PathPatch(path, **kwargs)

    def geometry(self) -> shapely.Geometry:
        """The union as a shapely geometry (a polygon, possibly with holes, or a multipolygon);
        parts without area (segments, points) are left out."""
        return UnionTable.of_sets([self.parts]).geometries(np.ones(1))[0]


@dataclass(frozen=True)
class UnionResult:
    """The reachable sets of a union method for one pedestrian: one
    :class:`~ped_pipeline.reachability.ReachabilityResult` per part (each from its own history).
    Quacks like a result where the chain and the rows read one: ``sets``, ``T``,
    ``residual_share``, ``finite`` and :meth:`gauges`."""

    parts: tuple[ReachabilityResult, ...]

    @property
    def sets(self) -> list[SetUnion]:
        """R₀ … R_steps, each the union of the parts' sets of that step."""
        return [SetUnion(step) for step in zip(*(p.sets for p in self.parts), strict=True)]

    @property
    def T(self) -> int:
        """Transition columns of all parts' models together."""
        return int(sum(p.T for p in self.parts))

    @property
    def residual_share(self) -> float:
        """Share of all parts' residuals inside their W (weighted by each part's columns)."""
        weights = np.array([p.T for p in self.parts], dtype=np.float64)
        shares = np.array([p.residual_share for p in self.parts], dtype=np.float64)
        return float(weights @ shares / weights.sum()) if weights.sum() else float(shares.mean())

    @property
    def finite(self) -> bool:
        return all(p.finite for p in self.parts)

    def gauges(self, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gauge (min over parts) and exact union area of R_1 … R_S against the truth (S, 2)."""
        gauges = np.min([p.gauges(truth)[0] for p in self.parts], axis=0)
        steps = len(np.asarray(truth))
        return gauges, union_areas([s.parts for s in self.sets[1 : steps + 1]])

    def encoded(self, steps: int) -> list[list[list[float]]]:
        """The parts of R_1 … R_steps as the :data:`UNION_PARTS` column stores them."""
        zonotopes = [p.sets[k] for k in range(1, steps + 1) for p in self.parts]
        centers, generators = stack_2d(zonotopes)
        merged, counts = sorted_directions_batch(generators)
        flat = [
            np.concatenate([centers[i], merged[i, 0, :n], merged[i, 1, :n]]).tolist()
            for i, n in enumerate(counts.tolist())
        ]
        width = len(self.parts)
        return [flat[k * width : (k + 1) * width] for k in range(steps)]


class UnionTable:
    """Many unions of convex parts, ready to be scaled: per union the parts' vertex polygons
    relative to each part's centre, so that the union with every part scaled by a factor λ about
    its own centre is one array operation and one batched overlay.

    Build it from stored parts (:meth:`of_encoded`, the :data:`UNION_PARTS` entries) or from
    zonotopes (:meth:`of_sets`)."""

    def __init__(self, owner: np.ndarray, centers: np.ndarray, generators: np.ndarray, n: int):
        self.n = int(n)
        self.owner = np.asarray(owner, dtype=np.int64)
        vertices = vertices_2d(centers, generators) if len(centers) else []
        sizes = np.array([len(v) for v in vertices], dtype=np.int64)
        polygonal = sizes >= 3  # segments and points have no area: left out of the union
        self._owner = self.owner[polygonal]
        # position of each polygonal part among its union's (the column of the union's row)
        order = np.argsort(self._owner, kind="stable")
        first = np.searchsorted(self._owner[order], self._owner[order])
        self._slot = np.empty(len(order), dtype=np.int64)
        self._slot[order] = np.arange(len(order)) - first
        self._width = int(self._slot.max()) + 1 if len(order) else 0
        kept = [v for v, keep in zip(vertices, polygonal, strict=True) if keep]
        self._ring = np.repeat(np.arange(len(kept)), sizes[polygonal])
        self._center = np.repeat(np.asarray(centers)[polygonal], sizes[polygonal], axis=0)
        self._relative = (np.concatenate(kept) if kept else np.zeros((0, 2))) - self._center

    @classmethod
    def of_sets(cls, unions: Sequence[Sequence[Zonotope]]) -> UnionTable:
        """From unions given as their parts (2-D zonotopes)."""
        owner = np.repeat(np.arange(len(unions)), [len(u) for u in unions])
        centers, generators = stack_2d([z for u in unions for z in u])
        return cls(owner, centers, generators, len(unions))

    @classmethod
    def of_encoded(cls, unions: Sequence[Sequence[Sequence[float]]]) -> UnionTable:
        """From stored parts: per union, its parts as the :data:`UNION_PARTS` column holds one
        step ([c_x, c_y, d_x1 … d_xp, d_y1 … d_yp] each)."""
        parts = [np.asarray(p, dtype=np.float64) for u in unions for p in u]
        bad = [i for i, p in enumerate(parts) if p.ndim != 1 or len(p) < 2 or len(p) % 2]
        if bad:
            raise ValueError(
                f"{UNION_PARTS}: part {bad[0]} is not [c_x, c_y, d_x…, d_y…] (length "
                f"{np.size(parts[bad[0]])})"
            )
        owner = np.repeat(np.arange(len(unions)), [len(u) for u in unions])
        width = max((len(p) // 2 - 1 for p in parts), default=0)
        centers = np.array([p[:2] for p in parts]).reshape(-1, 2)
        generators = np.zeros((len(parts), 2, width))
        for i, p in enumerate(parts):
            q = len(p) // 2 - 1
            generators[i, 0, :q], generators[i, 1, :q] = p[2 : 2 + q], p[2 + q :]
        return cls(owner, centers, generators, len(unions))

    def geometries(self, scale: np.ndarray) -> np.ndarray:
        """(n,) shapely geometries: union b with every part scaled by ``scale[b]`` (finite,
        ≥ 0) about its own centre; an empty polygon where no part has area."""
        factor = np.asarray(scale, dtype=np.float64)[self._owner][self._ring]
        coords = self._center + factor[:, None] * self._relative
        polygons = shapely.polygons(shapely.linearrings(coords, indices=self._ring))
        grid = np.full((self.n, max(self._width, 1)), None, dtype=object)
        grid[self._owner, self._slot] = polygons
        return shapely.union_all(grid, axis=1)

    def areas(self, scale: np.ndarray | float = 1.0) -> np.ndarray:
        """(n,) exact area of every union with its parts scaled by ``scale`` (one factor per
        union, or one for all) about their own centres; ∞ where the factor is ∞."""
        factor = np.broadcast_to(np.asarray(scale, dtype=np.float64), (self.n,))
        infinite = np.isinf(factor)
        out = np.full(self.n, np.inf)
        if (~infinite).any():
            # an infinite factor is computed at 1 (any valid geometry) and reported ∞
            areas = shapely.area(self.geometries(np.where(infinite, 1.0, factor)))
            out[~infinite] = areas[~infinite]
        return out


def union_areas(unions: Sequence[Sequence[Zonotope]]) -> np.ndarray:
    """Exact area of each union of 2-D zonotopes (the parts' vertex polygons, overlaps once)."""
    return UnionTable.of_sets(unions).areas()
