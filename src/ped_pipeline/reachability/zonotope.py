"""Zonotopes ⟨c, G⟩ = {c + Gβ : ‖β‖∞ ≤ 1}, generators as columns (docs/method.md §4).

Read like CORA's ``@zonotope`` class: the centre and the generator matrix are the whole state, and
each set operation is one method named as the literature names it:

==========================  ==========================================  =====================
operation                   here                                        CORA
==========================  ==========================================  =====================
linear map                  ``M @ Z``                                   ``mtimes``
Minkowski sum               ``Z1 + Z2``, ``Z + v``                      ``plus``
Cartesian product           ``Z1.cart_prod(Z2)``                        ``cartProd``
order reduction             ``Z.reduce(order, method="girard")``        ``reduce``
interval hull               ``Z.interval()``, ``Z.interval_hull()``     ``interval``
support function            ``Z.support(directions)``                   ``supportFunc``
exact vertices (2-D)        ``Z.vertices()``                            ``vertices``
exact area (2-D)            ``Z.area()``                                ``volume``
exact containment (2-D)     ``Z.contains(points)``                      ``contains``
exact gauge (2-D)           ``Z.gauge(points)``                         ``contains`` (scaling)
matplotlib patch (2-D)      ``Z.patch(**kwargs)``                       ``plot``
==========================  ==========================================  =====================

Nothing here over-approximates silently: only ``reduce`` and ``interval_hull`` return a larger
set, and only when called. :class:`SortedSupport2D` is the O(log q) support function of a centred
2-D zonotope with very many generators (the fast path of docs/method.md §4). :func:`gauge_2d` and
:func:`area_2d` are the batched forms of :meth:`Zonotope.gauge` and :meth:`Zonotope.area` (many
2-D zonotopes, generators padded with zero columns by :func:`stack_2d`), in a few array operations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .compiled import direction_keys, folded_keys, girard_into, sorted_prefix_sums

if TYPE_CHECKING:
    from matplotlib.patches import Polygon

FloatArray = NDArray[np.float64]

# Two sorted 2-D generators whose cross product is below this fraction of |g_i||g_j| are merged
# as parallel when vertices are listed (the set does not change; only collinear vertices go).
_PARALLEL_RTOL = 1e-12
# A key above every pseudo-angle (they lie in [−1, 1]): the padding columns of a batch sort last.
_PAD_KEY = 2.0
# A gauge ≤ 1 + this is inside: the round-off slack of ``contains`` (1e-9 of the reach, ≥ 1).
GAUGE_INSIDE_TOL = 1e-9


class Zonotope:
    """The zonotope ⟨c, G⟩ = {c + Gβ : ‖β‖∞ ≤ 1} ⊂ Rⁿ (docs/method.md §4).

    Args:
        center: c, shape (n,).
        generators: G, shape (n, q), one generator per **column**; ``None`` or q = 0 is the
            point {c}. Zero and parallel generators are allowed everywhere.

    Both arrays are copied and made read-only, so a zonotope is a value.
    """

    __slots__ = ("center", "generators")
    # Make NumPy defer ``ndarray @ Zonotope`` and ``ndarray + Zonotope`` to the methods below
    # instead of broadcasting over the array's elements.
    __array_ufunc__ = None

    center: FloatArray
    generators: FloatArray

    def __init__(self, center: ArrayLike, generators: ArrayLike | None = None) -> None:
        c = np.array(center, dtype=np.float64)
        if c.ndim != 1:
            raise ValueError(f"center must be a vector (n,), got shape {c.shape}")
        if generators is None:
            g = np.zeros((c.shape[0], 0))
        else:
            g = np.array(generators, dtype=np.float64)
            if g.ndim != 2 or g.shape[0] != c.shape[0]:
                raise ValueError(
                    f"generators must have shape (n, q) = ({c.shape[0]}, q) with generators as "
                    f"columns, got shape {g.shape}"
                )
        c.flags.writeable = False
        g.flags.writeable = False
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "generators", g)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Zonotope is immutable")

    @classmethod
    def _trusted(cls, center: FloatArray, generators: FloatArray) -> Zonotope:
        """Wrap arrays this package has just computed (float64, right shapes, not shared)."""
        z = object.__new__(cls)
        center.flags.writeable = False
        generators.flags.writeable = False
        object.__setattr__(z, "center", center)
        object.__setattr__(z, "generators", generators)
        return z

    # ------------------------------------------------------------------ basic properties
    @property
    def dim(self) -> int:
        """n, the dimension of the space."""
        return int(self.center.shape[0])

    @property
    def n_generators(self) -> int:
        """q, the number of generator columns (zero ones included)."""
        return int(self.generators.shape[1])

    @property
    def order(self) -> float:
        """q / n, the order of the zonotope as used by :meth:`reduce`."""
        return self.n_generators / self.dim

    def __repr__(self) -> str:
        return f"Zonotope(dim={self.dim}, n_generators={self.n_generators}, center={self.center})"

    # ------------------------------------------------------------------ set operations
    def __rmatmul__(self, matrix: ArrayLike) -> Zonotope:
        """Linear map M·Z = ⟨Mc, MG⟩ (exact; CORA ``mtimes``), M of shape (m, n)."""
        m = np.asarray(matrix, dtype=np.float64)
        if m.ndim != 2 or m.shape[1] != self.dim:
            raise ValueError(f"cannot map a {self.dim}-D zonotope by a matrix of shape {m.shape}")
        return Zonotope(m @ self.center, m @ self.generators)

    def __mul__(self, scalar: float) -> Zonotope:
        """Scaling a·Z = ⟨ac, aG⟩ by a real number."""
        if not np.isscalar(scalar):
            return NotImplemented
        a = float(scalar)  # type: ignore[arg-type]
        return Zonotope(a * self.center, a * self.generators)

    __rmul__ = __mul__

    def __add__(self, other: Zonotope | ArrayLike) -> Zonotope:
        """Minkowski sum Z₁ ⊕ Z₂ = ⟨c₁ + c₂, [G₁ G₂]⟩ (exact; CORA ``plus``), or a translation
        Z + v = ⟨c + v, G⟩ when ``other`` is a vector of shape (n,)."""
        if isinstance(other, Zonotope):
            if other.dim != self.dim:
                raise ValueError(f"Minkowski sum of a {self.dim}-D and a {other.dim}-D zonotope")
            return Zonotope(
                self.center + other.center, np.hstack([self.generators, other.generators])
            )
        v = np.asarray(other, dtype=np.float64)
        if v.shape != (self.dim,):
            raise ValueError(f"cannot translate a {self.dim}-D zonotope by shape {v.shape}")
        return Zonotope(self.center + v, self.generators)

    __radd__ = __add__

    def __sub__(self, vector: ArrayLike) -> Zonotope:
        """Translation Z − v (a vector only: the Minkowski difference is a different operation)."""
        if isinstance(vector, Zonotope):
            return NotImplemented
        return self + (-np.asarray(vector, dtype=np.float64))

    def cart_prod(self, other: Zonotope) -> Zonotope:
        """Cartesian product Z₁ × Z₂ = ⟨[c₁; c₂], blkdiag(G₁, G₂)⟩ (exact; CORA ``cartProd``)."""
        n1, q1 = self.generators.shape
        n2, q2 = other.generators.shape
        g = np.zeros((n1 + n2, q1 + q2))
        g[:n1, :q1] = self.generators
        g[n1:, q1:] = other.generators
        return Zonotope(np.concatenate([self.center, other.center]), g)

    def reduce(self, order: float, method: str = "girard") -> Zonotope:
        """Order reduction to at most ``n·order`` generators (sound: the result contains Z).

        Girard's method with CORA's rule (``reduce(Z, 'girard', order)``, docs/method.md §4): zero
        generators are deleted; if more than n·order remain, the ⌊n(order−1)⌋ generators with the
        largest score ‖g‖₁ − ‖g‖∞ are kept and the others are replaced by their interval hull
        diag(Σ|g|). A zonotope already within the order is returned with its zeros deleted.
        """
        if method != "girard":
            raise ValueError(f"unknown reduction method {method!r}; available: 'girard'")
        return Zonotope(self.center, reduce_girard(self.generators, order))

    def interval(self) -> tuple[FloatArray, FloatArray]:
        """Interval hull as bounds (lower, upper) = c ∓ Σ_j |g_j| (exact bounds; CORA ``interval``)."""
        r = np.abs(self.generators).sum(axis=1)
        return self.center - r, self.center + r

    def interval_hull(self) -> Zonotope:
        """Interval hull as the box zonotope ⟨c, diag(Σ_j |g_j|)⟩ (an over-approximation of Z)."""
        return Zonotope(self.center, np.diag(np.abs(self.generators).sum(axis=1)))

    def support(self, directions: ArrayLike) -> FloatArray | float:
        """Support function h_Z(d) = max_{x∈Z} dᵀx = dᵀc + Σ_j |dᵀg_j| (exact; CORA ``supportFunc``).

        ``directions`` is one direction (n,) (returns a float) or m directions (m, n) (returns (m,)).
        """
        d = np.asarray(directions, dtype=np.float64)
        h = d @ self.center + np.abs(d @ self.generators).sum(axis=-1)
        return float(h) if d.ndim == 1 else h

    # ------------------------------------------------------------------ exact 2-D geometry
    def _require_2d(self, what: str) -> None:
        if self.dim != 2:
            raise ValueError(
                f"{what} is implemented for 2-D zonotopes only (this one is {self.dim}-D)"
            )

    def vertices(self) -> FloatArray:
        """Exact vertices of a 2-D zonotope, counter-clockwise, shape (p, 2).

        Generators are folded to angles in [0, π), sorted, parallel ones merged; the boundary is
        walked from the lowest vertex c − Σg by +2g in angle order, then −2g. A full-dimensional
        zonotope with p distinct generator directions has 2p vertices; a segment has 2, a point 1.
        """
        self._require_2d("vertices")
        [v] = vertices_2d(self.center[None], self.generators[None])
        return v

    def area(self) -> float:
        """Exact area of a 2-D zonotope: 4·Σ_{i<j} |det[g_i g_j]| (docs/method.md §4; see :func:`area_2d`).

        Equals the shoelace area of :meth:`vertices`. Degenerate zonotopes (≤ 1 direction) have
        area 0.
        """
        self._require_2d("area")
        return float(area_2d(self.generators))

    def contains(self, points: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_] | bool:
        """Exact point containment for a 2-D zonotope, vectorised (docs/method.md §4).

        A point x is in Z iff |n_iᵀ(x − c)| ≤ Σ_j |n_iᵀ g_j| for the unit normal n_i of every
        generator direction (the facet normals of a 2-D zonotope). For a degenerate zonotope
        (all generators parallel, or none) the generator direction (or both axes) is added, so
        segments and points are handled exactly too.

        Args:
            points: (m, 2) array (returns m booleans) or one point (2,) (returns a bool).
            tol: slack on each inequality, relative to max(1, Σ_j |n_iᵀ g_j|): round-off only.
        """
        self._require_2d("contains")
        x = np.asarray(points, dtype=np.float64)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.shape[1] != 2:
            raise ValueError(f"points must have shape (m, 2), got {np.shape(points)}")
        g = _sorted_directions_2d(self.generators)
        unit = g / np.linalg.norm(g, axis=0)
        normals = np.vstack([-unit[1], unit[0]])  # (2, p)
        if g.shape[1] == 1:
            normals = np.hstack([normals, unit])
        elif g.shape[1] == 0:
            normals = np.eye(2)
        bound = np.abs(normals.T @ self.generators).sum(axis=1)  # (p,)
        slack = tol * np.maximum(1.0, bound)
        distance = normals.T @ x.T  # (p, m), then |n_iᵀ(x − c)| in place
        distance -= (normals.T @ self.center)[:, None]
        np.abs(distance, out=distance)
        inside = np.all(distance <= (bound + slack)[:, None], axis=0)
        return bool(inside[0]) if single else inside

    def gauge(self, points: ArrayLike) -> FloatArray | float:
        """Exact gauge of points for a 2-D zonotope: the smallest s ≥ 0 with x ∈ c + s·(Z − c).

        x ∈ Z iff the gauge is ≤ 1 (up to round-off); CORA's ``contains`` returns it as the
        ``scaling`` output. ∞ where no scaling reaches x (a segment and a point off its line, a
        point set and any other point). See :func:`gauge_2d` for the formula.

        Args:
            points: (m, 2) array (returns m gauges) or one point (2,) (returns a float).
        """
        self._require_2d("gauge")
        x = np.asarray(points, dtype=np.float64)
        if x.shape[-1:] != (2,) or x.ndim > 2:
            raise ValueError(f"points must have shape (m, 2), got {np.shape(points)}")
        s = gauge_2d(self.center, self.generators, x)
        return float(s) if x.ndim == 1 else s

    def patch(self, **kwargs: Any) -> Polygon:
        """A ``matplotlib.patches.Polygon`` of the exact 2-D set; keyword arguments go to it."""
        from matplotlib.patches import Polygon

        self._require_2d("patch")
        return Polygon(self.vertices(), closed=True, **kwargs)


def reduce_girard(generators: FloatArray, order: float) -> FloatArray:
    """Girard's order reduction of a generator matrix with CORA's rule (see :meth:`Zonotope.reduce`).

    Returns the reduced generator matrix: the kept generators in their order, then the box
    diag(Σ|g_reduced|) when it reduced.
    """
    if order < 1:
        raise ValueError(f"reduction order must be ≥ 1, got {order}")
    g = np.array(generators, dtype=np.float64, order="C")  # compacted in place: a copy
    n, q = g.shape
    out = np.empty((n, q + n))
    return out[:, : girard_into(g, q, float(order), out)]


def stack_2d(sets: list[Zonotope]) -> tuple[FloatArray, FloatArray]:
    """Centres (B, 2) and generators (B, 2, q_max) of B 2-D zonotopes, the generator matrices
    padded with zero columns (a zero generator does not change the set): the input of
    :func:`gauge_2d` and :func:`area_2d`."""
    q = max((z.n_generators for z in sets), default=0)
    centers = np.zeros((len(sets), 2))
    generators = np.zeros((len(sets), 2, q))
    for i, z in enumerate(sets):
        if z.dim != 2:
            raise ValueError(f"stack_2d takes 2-D zonotopes, set {i} is {z.dim}-D")
        centers[i] = z.center
        generators[i, :, : z.n_generators] = z.generators
    return centers, generators


def _folded_sorted_batch(generators: FloatArray) -> tuple[FloatArray, FloatArray]:
    """x and y rows (..., q) of batched 2-D generators (..., 2, q), each folded to an angle in
    [0, π) and sorted by angle along the last axis (as :func:`_folded_sorted_2d`, batched)."""
    gx, gy = generators[..., 0, :], generators[..., 1, :]
    sign = np.where((gy < 0) | ((gy == 0) & (gx < 0)), -1.0, 1.0)
    gx, gy = gx * sign, gy * sign
    order = np.argsort(np.arctan2(gy, gx), axis=-1, kind="stable")
    return np.take_along_axis(gx, order, -1), np.take_along_axis(gy, order, -1)


def area_2d(generators: ArrayLike) -> FloatArray:
    """Exact areas of 2-D zonotopes with generators (..., 2, q): shape (...), centres irrelevant.

    Area = 4·Σ_{i<j} |det[g_i g_j]|. With the generators folded to angles in [0, π) and sorted,
    every det[g_i g_j] (i < j) is ≥ 0, so the double sum is Σ_j det[S_j g_j] with the prefix sums
    S_j = Σ_{i<j} g_i: O(q log q) per set. Zero and parallel generators add 0.
    """
    g = np.asarray(generators, dtype=np.float64)
    if g.ndim < 2 or g.shape[-2] != 2:
        raise ValueError(f"generators must have shape (..., 2, q), got {g.shape}")
    gx, gy = _folded_sorted_batch(g)
    sx = np.cumsum(gx, axis=-1) - gx  # S_j = Σ_{i<j} g_i
    sy = np.cumsum(gy, axis=-1) - gy
    return 4.0 * np.sum(sx * gy - sy * gx, axis=-1)


def gauge_2d(centers: ArrayLike, generators: ArrayLike, points: ArrayLike) -> FloatArray:
    """Exact gauges of points for 2-D zonotopes, batched: the smallest s ≥ 0 with
    x ∈ c + s·(Z − c), for Z = ⟨c, G⟩; ∞ where no s exists.

    For d = x − c and any direction n, x ∈ c + s·(Z − c) implies |nᵀd| ≤ s·Σ_i |nᵀg_i|, so each
    n gives a lower bound |nᵀd| / Σ_i |nᵀg_i|, and over the facet normals of a full-dimensional
    2-D zonotope (the generators turned by 90°) the largest bound is the gauge. With the
    generators folded to [0, π) and sorted by angle, nᵀ_j g_i = det[g_j g_i] is ≥ 0 for i > j and
    ≤ 0 for i < j, so Σ_i |nᵀ_j g_i| = det[g_j, S − 2·S_j] with S = Σ_i g_i and the prefix sums
    S_j = Σ_{i<j} g_i: all facets in O(q log q). The direction n = d is added: it changes nothing
    for a full-dimensional set and makes the degenerate ones exact (a segment: finite only on its
    line, where n = d is the line's direction; a point, zero generators included: 0 at c, ∞
    elsewhere). Sums below 1e-12 of their scale count as 0 (parallel generators, as in
    :meth:`Zonotope.vertices`).

    Args:
        centers: c, (..., 2).
        generators: G, (..., 2, q) (pad with zero columns to stack sets of different q:
            :func:`stack_2d`).
        points: x, (..., 2).
        The leading axes broadcast (e.g. generators (S, 2, q) shared by N instances with centres
        and points (N, S, 2)).

    Returns:
        The gauges, shape of the broadcast leading axes.
    """
    g = np.asarray(generators, dtype=np.float64)
    if g.ndim < 2 or g.shape[-2] != 2:
        raise ValueError(f"generators must have shape (..., 2, q), got {g.shape}")
    d = np.asarray(points, dtype=np.float64) - np.asarray(centers, dtype=np.float64)
    if d.shape[-1] != 2:
        raise ValueError(f"centers and points must have shape (..., 2), got {d.shape}")
    gx, gy = _folded_sorted_batch(g)  # (G..., q)
    norm = np.hypot(gx, gy)
    total_norm = norm.sum(axis=-1, keepdims=True)  # the scale of every support value
    sx, sy = gx.sum(axis=-1, keepdims=True), gy.sum(axis=-1, keepdims=True)
    px = sx - 2.0 * (np.cumsum(gx, axis=-1) - gx)  # S − 2·S_j
    py = sy - 2.0 * (np.cumsum(gy, axis=-1) - gy)
    support = np.abs(gx * py - gy * px)  # Σ_i |nᵀ_j g_i| for n_j = g_j turned by 90°
    support_zero = support <= _PARALLEL_RTOL * norm * total_norm
    dx, dy = d[..., 0, None], d[..., 1, None]
    d_norm = np.hypot(dx, dy)
    reach = np.abs(gx * dy - gy * dx)  # |nᵀ_j d|
    reach_zero = reach <= _PARALLEL_RTOL * norm * d_norm
    with np.errstate(divide="ignore", invalid="ignore"):
        facet = np.where(reach_zero, 0.0, np.where(support_zero, np.inf, reach / support))
        along = np.abs(gx * dx + gy * dy).sum(axis=-1, keepdims=True)  # Σ_i |dᵀg_i|
        own = np.where(
            d_norm == 0,
            0.0,
            np.where(along <= _PARALLEL_RTOL * d_norm * total_norm, np.inf, d_norm**2 / along),
        )
    return np.maximum(np.max(facet, axis=-1, initial=0.0), own[..., 0])


def _fold_2d(generators: FloatArray) -> FloatArray:
    """Each 2-D generator g replaced by ±g so that its angle lies in [0, π) (the set is unchanged)."""
    flip = (generators[1] < 0) | ((generators[1] == 0) & (generators[0] < 0))
    return np.where(flip, -generators, generators)


def _folded_sorted_2d(generators: FloatArray) -> FloatArray:
    """2-D generators folded to angles in [0, π) and sorted by angle: (2, q)."""
    return np.vstack(_folded_sorted_batch(generators))


def _sorted_directions_2d(generators: FloatArray) -> FloatArray:
    """Non-zero 2-D generators, folded to [0, π), sorted by angle, parallel ones summed: (2, p)."""
    merged, counts = sorted_directions_batch(generators[None])
    return merged[0, :, : counts[0]]


def sorted_directions_batch(generators: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
    """:func:`_sorted_directions_2d` of B sets at once, generators (B, 2, q) (zero columns are
    padding): the merged directions (B, 2, p_max), each set's first ``counts`` (B,) columns,
    zero columns after.

    Zero generators are sorted last and never start a direction; a non-zero one starts a new
    direction unless it is parallel to the one before it (|det| ≤ 1e-12 of the norms' product);
    a direction's generators are summed left to right. A set whose first and last directions
    are parallel (angles at 0 and just below π: antiparallel before folding) gets them merged
    into the first (first − last)."""
    g = np.asarray(generators, dtype=np.float64)
    n_sets, q = g.shape[0], g.shape[2]
    if q == 0:
        return np.zeros((n_sets, 2, 1)), np.zeros(n_sets, dtype=np.int64)
    real = (g != 0.0).any(axis=1)  # (B, q)
    gx, gy = g[:, 0], g[:, 1]
    sign = np.where((gy < 0) | ((gy == 0) & (gx < 0)), -1.0, 1.0)
    gx, gy = gx * sign, gy * sign
    key = np.where(real, np.arctan2(gy, gx), np.inf)  # zeros last
    order = np.argsort(key, axis=-1, kind="stable")
    gx, gy = np.take_along_axis(gx, order, -1), np.take_along_axis(gy, order, -1)
    real = np.take_along_axis(real, order, -1)
    norms = np.sqrt(gx * gx + gy * gy)
    cross = gx[:, :-1] * gy[:, 1:] - gy[:, :-1] * gx[:, 1:]
    new = np.abs(cross) > _PARALLEL_RTOL * norms[:, :-1] * norms[:, 1:]
    starts = np.concatenate([np.ones((n_sets, 1), dtype=bool), new & real[:, 1:]], axis=1)
    starts &= real
    group = np.cumsum(starts, axis=1) - 1  # each column's direction (zeros: the last one)
    counts = starts.sum(axis=1)
    width = max(int(counts.max(initial=0)), 1)
    merged = np.zeros((n_sets, 2, width))
    rows = np.repeat(np.arange(n_sets), q)
    at = np.maximum(group, 0).ravel()
    np.add.at(merged[:, 0], (rows, at), gx.ravel())  # left to right, as reduceat sums
    np.add.at(merged[:, 1], (rows, at), gy.ravel())
    # Directions at angle 0 and just below π are parallel too: the last merged into the first.
    last = np.maximum(counts - 1, 0)
    b = np.arange(n_sets)
    first_g, last_g = merged[:, :, 0], merged[b, :, last]
    cross = first_g[:, 0] * last_g[:, 1] - first_g[:, 1] * last_g[:, 0]
    scale = np.linalg.norm(first_g, axis=1) * np.linalg.norm(last_g, axis=1)
    wrap = (counts >= 2) & (np.abs(cross) <= _PARALLEL_RTOL * scale)
    if wrap.any():
        merged[wrap, :, 0] = first_g[wrap] - last_g[wrap]
        merged[wrap, :, last[wrap]] = 0.0
        counts = counts - wrap
    return merged, counts


def vertices_2d(centers: ArrayLike, generators: ArrayLike) -> list[FloatArray]:
    """Exact vertices of B 2-D zonotopes ⟨c_b, G_b⟩ (centres (B, 2), generators (B, 2, q),
    zero columns as padding) in one pass: :meth:`Zonotope.vertices` of each, counter-clockwise,
    (p_b, 2) each (2 per direction; a segment 2, a point 1).

    The boundary is walked from the lowest vertex c − Σg by +2g in angle order, then −2g; the
    steps of all sets are one padded cumulative sum (zero steps add nothing)."""
    c = np.asarray(centers, dtype=np.float64)
    g, counts = sorted_directions_batch(np.asarray(generators, dtype=np.float64))
    width = g.shape[2]
    start = c - g.sum(axis=2)  # (B, 2)
    walk = np.cumsum(np.concatenate([2.0 * g, -2.0 * g], axis=2), axis=2)  # (B, 2, 2·width)
    points = np.concatenate([start[:, None, :], start[:, None, :] + walk.transpose(0, 2, 1)], 1)
    # vertex j ≤ p: after j up-steps; vertex p + i: after the p up-steps and i down-steps
    j = np.arange(2 * width)[None, :]
    p = counts[:, None]
    index = np.minimum(np.where(j <= p, j, width + j - p), 2 * width)
    ordered = np.take_along_axis(points, index[:, :, None], 1)  # (B, 2·width, 2)
    sizes = np.maximum(2 * counts, 1)
    return [ordered[b, : sizes[b]] for b in range(len(c))]


class SortedSupport2D:
    """Support function of a centred 2-D zonotope ⟨0, G⟩ with very many generators (docs/method.md §4).

    h(d) = Σ_i |g_iᵀd|. Fold every g_i to an angle in [0, π] (g_y ≥ 0), sort by angle once and
    take prefix sums S_j = Σ_{i<j} g_(i). Fold d the same way (h(−d) = h(d)), at angle φ. The
    generators with g_iᵀd > 0 are then contiguous in angle order: the suffix of angles
    > φ − π/2 when φ ≥ π/2, else the prefix of angles < φ + π/2, found by one binary search for
    the boundary direction (d turned by ∓90°). With S₊ their sum and S the sum of all,
    h(d) = (2·S₊ − S)ᵀd. Generators on the boundary have g_iᵀd = 0 and count on either side.
    Exact up to round-off; O(q log q) once, O(log q) per direction, memory O(q).

    Angles are compared through the pseudo-angle −x/(|x| + |y|), which increases with the angle on
    [0, π] and needs no trigonometry.

    Args:
        generators: G, shape (2, q), generators as columns.
    """

    __slots__ = ("_keys", "_p2")

    def __init__(self, generators: ArrayLike) -> None:
        g = np.asarray(generators, dtype=np.float64)
        if g.ndim != 2 or g.shape[0] != 2:
            raise ValueError(f"generators must have shape (2, q), got {g.shape}")
        keys, p2 = sorted_supports(g[None], [g.shape[1]])
        self._keys = keys[0]
        self._p2 = p2[0]  # 2·S_j − S per axis, j = 0..q (S_0 = 0, S_q = S): (2, q + 1)

    def block(self) -> tuple[FloatArray, FloatArray]:
        """Its sorted keys (1, q) and prefix sums (1, 2, q + 1): a block of
        :class:`SortedSupports2D`."""
        return self._keys[None], self._p2[None]

    def _coefficients(self, directions: FloatArray) -> FloatArray:
        """(2, m): for directions d = (d_x, d_y) (columns), the row 2·S[idx] − S of each, so that
        h(d) = (2·S[idx] − S)ᵀ(d·sign(d_x)).

        Folding d to d_y ≥ 0 and choosing the prefix (d_x > 0) or suffix (d_x < 0) case, then
        multiplying through by the signs, gives the boundary's pseudo-angle
        d_y / (d_x + sign(d_x)(|d_y| + tiny)) and h(d) = ±(2·S[idx] − S)ᵀd_folded.
        """
        return self._p2.take(self._keys.searchsorted(direction_keys(*directions)), axis=1)

    def total(self, directions: FloatArray) -> float:
        """Σ_j h(d_j) over the columns of ``directions`` (2, m) (the per-step term of the
        reachability recursion, in few array operations)."""
        signed = directions * np.copysign(1.0, directions[0])
        return float(np.vdot(self._coefficients(directions), signed))

    def __call__(self, directions: ArrayLike) -> FloatArray | float:
        """h(d) for one direction (2,) (returns a float) or m directions (m, 2) (returns (m,))."""
        d = np.atleast_2d(np.asarray(directions, dtype=np.float64)).T  # (2, m)
        h = (self._coefficients(d) * (d * np.copysign(1.0, d[0]))).sum(axis=0)
        return float(h[0]) if np.ndim(directions) == 1 else h


def sorted_supports(generators: FloatArray, counts: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Sorted pseudo-angle keys (M, q) and prefix sums 2·S_j − S (M, 2, q + 1) of M zonotopes
    ⟨0, G_m⟩ (rows 0 and 1 of ``generators`` (M, ≥ 2, q)) with ``counts[m]`` real columns each
    (a block of :class:`SortedSupports2D`; the padding's keys sort last): the generators folded
    to g_y ≥ 0, keyed and prefix-summed compiled (``compiled.folded_keys``,
    ``compiled.sorted_prefix_sums``), sorted by NumPy's argsort."""
    g = np.require(generators, np.float64, ["C", "W"])
    columns = np.require(counts, np.int64, ["C", "W"])
    fx, fy, keys = folded_keys(g, columns, _PAD_KEY)
    return sorted_prefix_sums(keys, fx, fy, np.argsort(keys, axis=-1))


class SortedSupports2D:
    """:class:`SortedSupport2D` of M centred 2-D zonotopes at once, each with its own generators
    (padded with zero columns to one width): the rows of sorted keys and prefix sums that
    ``compiled.sorted_support_total`` searches.

    Built from sorted blocks (:func:`sorted_supports` of generators (M, 2, q) with each one's
    number of real columns, or :meth:`SortedSupport2D.block`): one block as it is, several end
    to end.
    """

    __slots__ = ("_keys", "_p2")

    def __init__(self, blocks: list[tuple[FloatArray, FloatArray]]) -> None:
        """From blocks of sorted keys (M_i, w_i) and prefix sums (M_i, 2, w_i + 1)
        (:func:`sorted_supports`): one is kept as it is; several are written end to end (row r
        of the second block is row r + M₁), padded to the widest: keys above all others, prefix
        sums never read there."""
        if len(blocks) == 1:
            self._keys, self._p2 = blocks[0]
            return
        width = max(k.shape[1] for k, _ in blocks)
        rows = sum(len(k) for k, _ in blocks)
        self._keys = np.full((rows, width), _PAD_KEY)
        self._p2 = np.zeros((rows, 2, width + 1))
        row = 0
        for k, p2 in blocks:  # one copy per block
            n, w = k.shape
            self._keys[row : row + n, :w] = k
            self._p2[row : row + n, :, : w + 1] = p2
            row += n

    @property
    def arrays(self) -> tuple[FloatArray, FloatArray]:
        """The sorted keys (M, w) and the prefix sums (M, 2, w + 1), as
        ``compiled.sorted_support_total`` reads them."""
        return self._keys, self._p2
