"""Zonotopes ⟨c, G⟩ = {c + Gβ : ‖β‖∞ ≤ 1}, generators as columns (METHOD.md §4).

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
matplotlib patch (2-D)      ``Z.patch(**kwargs)``                       ``plot``
==========================  ==========================================  =====================

Nothing here over-approximates silently: only ``reduce`` and ``interval_hull`` return a larger
set, and only when called. :class:`SortedSupport2D` is the O(log q) support function of a centred
2-D zonotope with very many generators (the fast path of METHOD.md §4).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from matplotlib.patches import Polygon

FloatArray = NDArray[np.float64]

# Two sorted 2-D generators whose cross product is below this fraction of |g_i||g_j| are merged
# as parallel when vertices are listed (the set does not change; only collinear vertices go).
_PARALLEL_RTOL = 1e-12
_TINY = np.finfo(np.float64).tiny  # keeps 0/0 out of pseudo-angles of zero directions


class Zonotope:
    """The zonotope ⟨c, G⟩ = {c + Gβ : ‖β‖∞ ≤ 1} ⊂ Rⁿ (METHOD.md §4).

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

        Girard's method with CORA's rule (``reduce(Z, 'girard', order)``, METHOD.md §4): zero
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
            raise ValueError(f"{what} is implemented for 2-D zonotopes only (this one is {self.dim}-D)")

    def vertices(self) -> FloatArray:
        """Exact vertices of a 2-D zonotope, counter-clockwise, shape (p, 2).

        Generators are folded to angles in [0, π), sorted, parallel ones merged; the boundary is
        walked from the lowest vertex c − Σg by +2g in angle order, then −2g. A full-dimensional
        zonotope with p distinct generator directions has 2p vertices; a segment has 2, a point 1.
        """
        self._require_2d("vertices")
        g = _sorted_directions_2d(self.generators)
        if g.shape[1] == 0:
            return self.center[None, :].copy()
        if g.shape[1] == 1:
            return np.stack([self.center - g[:, 0], self.center + g[:, 0]])
        steps = np.hstack([2.0 * g, -2.0 * g])[:, :-1]
        start = self.center - g.sum(axis=1)
        return np.vstack([start, start + np.cumsum(steps, axis=1).T])

    def area(self) -> float:
        """Exact area of a 2-D zonotope: 4·Σ_{i<j} |det[g_i g_j]| (METHOD.md §4).

        With the generators folded and sorted by angle every det[g_i g_j] (i < j) is ≥ 0, so the
        double sum is Σ_j det[S_j g_j] with the prefix sums S_j = Σ_{i<j} g_i: O(q log q). Equals
        the shoelace area of :meth:`vertices`. Degenerate zonotopes (≤ 1 direction) have area 0.
        """
        self._require_2d("area")
        g = _sorted_directions_2d(self.generators)
        if g.shape[1] < 2:
            return 0.0
        s = np.cumsum(g, axis=1) - g  # S_j = Σ_{i<j} g_i
        return float(4.0 * np.sum(s[0] * g[1] - s[1] * g[0]))

    def contains(self, points: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_] | bool:
        """Exact point containment for a 2-D zonotope, vectorised (METHOD.md §4).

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
        distance = np.abs(normals.T @ (x - self.center).T)  # (p, m): |n_iᵀ(x − c)|
        inside = np.all(distance <= (bound + slack)[:, None], axis=0)
        return bool(inside[0]) if single else inside

    def patch(self, **kwargs: Any) -> Polygon:
        """A ``matplotlib.patches.Polygon`` of the exact 2-D set; keyword arguments go to it."""
        from matplotlib.patches import Polygon

        self._require_2d("patch")
        return Polygon(self.vertices(), closed=True, **kwargs)


def reduce_girard(generators: FloatArray, order: float) -> FloatArray:
    """Girard's order reduction of a generator matrix with CORA's rule (see :meth:`Zonotope.reduce`).

    Returns the reduced generator matrix: kept generators in their original order, then the box.
    """
    if order < 1:
        raise ValueError(f"reduction order must be ≥ 1, got {order}")
    a = np.abs(generators)
    norm1 = a.sum(axis=0)
    g = generators
    if not norm1.all():  # CORA deletes zero generators first
        nonzero = norm1 > 0
        g, a, norm1 = g[:, nonzero], a[:, nonzero], norm1[nonzero]
    n, q = g.shape
    if q <= n * order:
        return g
    n_boxed = q - int(np.floor(n * (order - 1)))
    score = norm1 - a.max(axis=0)  # ‖g‖₁ − ‖g‖∞
    part = np.argpartition(score, n_boxed - 1) if n_boxed < q else np.arange(q)
    kept = np.sort(part[n_boxed:])
    return np.hstack([g[:, kept], np.diag(a[:, part[:n_boxed]].sum(axis=1))])


def _fold_2d(generators: FloatArray) -> FloatArray:
    """Each 2-D generator g replaced by ±g so that its angle lies in [0, π) (the set is unchanged)."""
    flip = (generators[1] < 0) | ((generators[1] == 0) & (generators[0] < 0))
    return np.where(flip, -generators, generators)


def _sorted_directions_2d(generators: FloatArray) -> FloatArray:
    """Non-zero 2-D generators, folded to [0, π), sorted by angle, parallel ones summed: (2, p)."""
    g = _fold_2d(generators[:, np.any(generators != 0.0, axis=0)])
    if g.shape[1] < 2:
        return g
    g = g[:, np.argsort(np.arctan2(g[1], g[0]), kind="stable")]
    norms = np.linalg.norm(g, axis=0)
    cross = g[0, :-1] * g[1, 1:] - g[1, :-1] * g[0, 1:]
    new_direction = np.abs(cross) > _PARALLEL_RTOL * norms[:-1] * norms[1:]
    starts = np.flatnonzero(np.concatenate([[True], new_direction]))
    g = np.add.reduceat(g, starts, axis=1)
    # Angles just below π and at 0 are parallel too (antiparallel after folding): merge them.
    if g.shape[1] >= 2:
        first, last = g[:, 0], g[:, -1]
        cross = first[0] * last[1] - first[1] * last[0]
        if abs(cross) <= _PARALLEL_RTOL * np.linalg.norm(first) * np.linalg.norm(last):
            g = np.hstack([(first - last)[:, None], g[:, 1:-1]])
    return g


class SortedSupport2D:
    """Support function of a centred 2-D zonotope ⟨0, G⟩ with very many generators (METHOD.md §4).

    h(d) = Σ_i |g_iᵀ d|. After folding every g_i to an angle in [0, π), sorting once and taking
    prefix sums, the generators with g_iᵀd > 0 are a prefix or a suffix of the sorted list, found
    by binary search; then h(d) = (2·S₊ − S)ᵀd with S₊ their sum and S the sum of all. Exact (up to
    round-off), O(q log q) once and O(log q) per direction, memory O(q).

    Args:
        generators: G, shape (2, q), generators as columns.
    """

    __slots__ = ("_keys", "_prefix", "_total")

    def __init__(self, generators: ArrayLike) -> None:
        g = np.asarray(generators, dtype=np.float64)
        if g.ndim != 2 or g.shape[0] != 2:
            raise ValueError(f"generators must have shape (2, q), got {g.shape}")
        # Fold to y ≥ 0, i.e. angles in [0, π] (angle π, y = 0 with x < 0, sorts last and is
        # classified correctly by both the prefix and the suffix rule).
        folded = g * np.copysign(1.0, g[1])
        keys = -folded[0] / (np.abs(g[0]) + np.abs(g[1]) + _TINY)  # pseudo-angle, ↑ with angle
        order = np.argsort(keys)
        self._keys = keys[order]
        self._prefix = np.zeros((g.shape[1] + 1, 2))
        np.cumsum(folded[:, order].T, axis=0, out=self._prefix[1:])
        self._total = self._prefix[-1]

    def total(self, directions: FloatArray) -> float:
        """Σ_j h(d_j) over the columns of ``directions`` (2, m): the same search as
        :meth:`__call__`, summed (this is the per-step term of the reachability recursion)."""
        d = np.where(directions[1] < 0, -directions, directions)  # h(−d) = h(d): d_y ≥ 0
        sign = np.copysign(1.0, d[0])  # −1: suffix case (φ ≥ π/2), +1: prefix case
        key = sign * d[1] / (np.abs(d[0]) + d[1] + _TINY)
        prefix = self._prefix[self._keys.searchsorted(key)]  # (m, 2)
        d = d * sign
        return float(2.0 * np.einsum("ij,ji->", prefix, d) - self._total @ d.sum(axis=1))

    def __call__(self, directions: ArrayLike) -> FloatArray | float:
        """h(d) for one direction (2,) (returns a float) or m directions (m, 2) (returns (m,))."""
        d = np.asarray(directions, dtype=np.float64)
        single = d.ndim == 1
        d = np.atleast_2d(d)
        # h(−d) = h(d): fold d to an angle φ ∈ [0, π) as well.
        flip = (d[:, 1] < 0) | ((d[:, 1] == 0) & (d[:, 0] < 0))
        d = np.where(flip[:, None], -d, d)
        dx, dy = d[:, 0], d[:, 1]
        # φ ≥ π/2 (dx ≤ 0): g_iᵀd > 0 for the suffix of angles > φ − π/2, else for the prefix of
        # angles < φ + π/2. The boundary b = d rotated by ∓90° has pseudo-angle key ∓dy/(|dx|+dy).
        # Generators exactly on the boundary have g_iᵀd = 0, so one searchsorted serves both.
        suffix = dx <= 0
        norm1 = np.abs(dx) + dy
        with np.errstate(invalid="ignore", divide="ignore"):
            key = np.where(suffix, -dy, dy) / norm1
        idx = np.searchsorted(self._keys, key)
        # prefix: S₊ = prefix[idx], h = (2S₊ − S)ᵀd; suffix: S₊ = S − prefix[idx], h = (S − 2·prefix)ᵀd.
        h = np.einsum("ij,ij->i", 2.0 * self._prefix[idx] - self._total, d)
        h = np.where(suffix, -h, h)
        h[norm1 == 0] = 0.0
        return float(h[0]) if single else h
