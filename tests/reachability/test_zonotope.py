"""Zonotope algebra against independent oracles (LP feasibility, convex hulls, brute force)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from ped_pipeline.reachability import SortedSupport2D, Zonotope
from ped_pipeline.reachability.compiled import lowest_scores
from ped_pipeline.reachability.zonotope import area_2d, gauge_2d, reduce_girard, stack_2d


def corners(z: Zonotope) -> np.ndarray:
    """All c + Gβ, β ∈ {−1, 1}^q (brute force; q ≤ 12)."""
    betas = np.array(list(itertools.product([-1.0, 1.0], repeat=z.n_generators)))
    if z.n_generators == 0:
        return z.center[None, :]
    return z.center + betas @ z.generators.T


def directions(m: int, n: int = 2, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(m, n))
    if n == 2:
        axes = np.array([[1, 0], [0, 1], [-1, 0], [0, -1], [1, 1], [-1, 1]], dtype=float)
        d = np.vstack([d, axes])
    return d


def gauge(z: Zonotope, x: np.ndarray) -> float:
    """LP oracle (HiGHS): min t s.t. Gβ = x − c, |β_i| ≤ t. x ∈ Z iff the gauge is ≤ 1."""
    q = z.n_generators
    cost = np.r_[np.zeros(q), 1.0]
    a_eq = np.hstack([z.generators, np.zeros((z.dim, 1))])
    eye = np.eye(q)
    a_ub = np.vstack([np.hstack([eye, -np.ones((q, 1))]), np.hstack([-eye, -np.ones((q, 1))])])
    res = linprog(
        cost,
        A_ub=a_ub,
        b_ub=np.zeros(2 * q),
        A_eq=a_eq,
        b_eq=x - z.center,
        bounds=[(None, None)] * q + [(0, None)],
        method="highs",
    )
    return res.fun if res.status == 0 else np.inf


def random_zonotope(rng: np.random.Generator, q: int, kind: str = "general") -> Zonotope:
    g = rng.normal(size=(2, q))
    if kind == "parallel":  # pairs of parallel and antiparallel generators, and a zero one
        g[:, 1] = -2.5 * g[:, 0]
        g[:, 2] = 0.0
        g[:, 3] = 0.3 * g[:, 0]
    return Zonotope(rng.normal(size=2), g)


# ------------------------------------------------------------------------------ construction
def test_construction_validates_copies_and_freezes():
    c, g = np.array([1.0, 2.0]), np.array([[1.0, 0.0], [0.0, 1.0]])
    z = Zonotope(c, g)
    c[0] = 99.0
    assert z.center[0] == 1.0
    with pytest.raises(ValueError):
        z.center[0] = 5.0
    with pytest.raises(AttributeError):
        z.center = np.zeros(2)  # type: ignore[misc]
    assert Zonotope([0.0, 0.0]).generators.shape == (2, 0)
    with pytest.raises(ValueError, match="columns"):
        Zonotope([0.0, 0.0], [[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError, match="vector"):
        Zonotope([[0.0, 0.0]])
    assert z.dim == 2 and z.n_generators == 2 and z.order == 1.0


# ------------------------------------------------------------------------------ set operations
def test_linear_map_sum_translation_and_cartesian_product(rng):
    z1 = Zonotope(rng.normal(size=2), rng.normal(size=(2, 4)))
    z2 = Zonotope(rng.normal(size=2), rng.normal(size=(2, 3)))
    m = rng.normal(size=(3, 2))
    d2, d3 = directions(50), directions(50, 3)
    # Linear map: h_{MZ}(d) = h_Z(Mᵀd).
    np.testing.assert_allclose((m @ z1).support(d3), z1.support(d3 @ m), rtol=1e-12)
    # Minkowski sum: h_{Z1⊕Z2} = h_{Z1} + h_{Z2}; a NumPy vector on either side translates.
    np.testing.assert_allclose((z1 + z2).support(d2), z1.support(d2) + z2.support(d2), rtol=1e-12)
    v = np.array([3.0, -1.0])
    for shifted in (z1 + v, v + z1, z1 - (-v)):
        assert isinstance(shifted, Zonotope)
        np.testing.assert_allclose(shifted.support(d2), z1.support(d2) + d2 @ v, rtol=1e-12)
    np.testing.assert_allclose((2.0 * z1).support(d2), 2.0 * z1.support(d2), rtol=1e-12)
    # Cartesian product: h([d1; d2]) = h_1(d1) + h_2(d2), block-diagonal generators.
    p = z1.cart_prod(z2)
    d4 = directions(50, 4)
    np.testing.assert_allclose(p.support(d4), z1.support(d4[:, :2]) + z2.support(d4[:, 2:]))
    assert np.all(p.generators[2:, :4] == 0) and np.all(p.generators[:2, 4:] == 0)
    with pytest.raises(ValueError):
        z1 + Zonotope(np.zeros(3))
    with pytest.raises(ValueError):
        np.eye(3) @ z1


def test_support_function_matches_brute_force(rng):
    z = Zonotope(rng.normal(size=3), rng.normal(size=(3, 7)))
    d = directions(40, 3)
    np.testing.assert_allclose(z.support(d), (d @ corners(z).T).max(axis=1), rtol=1e-12)
    assert isinstance(z.support(d[0]), float)


def test_interval_hull(rng):
    z = Zonotope(rng.normal(size=2), rng.normal(size=(2, 6)))
    lo, hi = z.interval()
    pts = corners(z)
    np.testing.assert_allclose(lo, pts.min(axis=0))
    np.testing.assert_allclose(hi, pts.max(axis=0))
    box = z.interval_hull()
    assert box.n_generators == 2
    assert np.all(box.support(directions(100)) >= z.support(directions(100)) - 1e-12)


# ------------------------------------------------------------------------------ reduction
@pytest.mark.parametrize("order", [1, 2, 3.5, 10])
def test_girard_reduction_contains_the_original(rng, order):
    for n, q in [(2, 60), (4, 40)]:
        z = Zonotope(rng.normal(size=n), rng.normal(size=(n, q)) * rng.exponential(size=q))
        r = z.reduce(order)
        assert r.n_generators <= n * order
        d = directions(500, n)
        assert np.all(r.support(d) >= z.support(d) - 1e-12)
        np.testing.assert_array_equal(r.center, z.center)


def test_girard_follows_cora_rule():
    # Scores ‖g‖₁ − ‖g‖∞ = min(|gx|, |gy|): 0, 0.1, 2, 0.5, 3, 0; order 2 keeps ⌊2·1⌋ = 2.
    g = np.array([[1.0, 1.0, 2.0, 0.5, 3.0, 0.0], [0.0, 0.1, 2.0, 4.0, 3.0, 7.0]])
    r = reduce_girard(g, 2)
    kept = r[:, np.argsort(r[0, :2])]
    np.testing.assert_array_equal(kept, g[:, [2, 4]])  # the best two
    np.testing.assert_allclose(r[:, 2:], np.diag([1.0 + 1.0 + 0.5, 0.1 + 4.0 + 7.0]))
    # Zero generators are deleted first (then this one is within the order and unchanged).
    g0 = np.array([[1.0, 0.0, 2.0], [1.0, 0.0, -1.0]])
    np.testing.assert_array_equal(reduce_girard(g0, 2), g0[:, [0, 2]])
    with pytest.raises(ValueError):
        Zonotope(np.zeros(2), g).reduce(2, method="pca")


def test_girard_boxes_the_lowest_scores_ties_to_the_lower_index(rng):
    """The boxed generators are the first of a stable sort by score, for few (one pass) and many
    (a sort) to box, with many ties; so a batch and one call per pedestrian box the same."""
    for count in (1, 3, 8, 32, 33, 60):
        score = rng.integers(0, 5, size=90).astype(float)  # ties everywhere
        np.testing.assert_array_equal(
            np.sort(lowest_scores(score, count)), np.sort(np.argsort(score, kind="stable")[:count])
        )
    # four generators of score min(|x|, |y|) = 1 and a zero one; order 1.5 keeps ⌊2·0.5⌋ = 1:
    # the last, boxing the three before it
    g = np.array([[1.0, 1.0, 0.0, 1.0, 1.0], [5.0, 6.0, 0.0, 7.0, 8.0]])
    r = reduce_girard(g, 1.5)
    np.testing.assert_array_equal(r, [[1.0, 3.0, 0.0], [8.0, 0.0, 18.0]])


# ------------------------------------------------------------------------------ 2-D geometry
@pytest.mark.parametrize("kind", ["general", "parallel"])
def test_vertices_and_area_match_the_convex_hull(rng, kind):
    for q in [2, 3, 5, 8, 11]:
        z = random_zonotope(rng, max(q, 5) if kind == "parallel" else q, kind)
        hull = ConvexHull(corners(z))
        v = z.vertices()
        # Vertices are the hull's vertices, counter-clockwise.
        expected = hull.points[hull.vertices]
        assert len(v) == len(expected)
        for p in expected:
            assert np.min(np.linalg.norm(v - p, axis=1)) < 1e-9
        shoelace = 0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
        assert shoelace > 0
        g = z.generators
        pairwise = 4 * sum(
            abs(np.linalg.det(g[:, [i, j]])) for i in range(g.shape[1]) for j in range(i)
        )
        for area in (z.area(), shoelace, pairwise):
            assert area == pytest.approx(hull.volume, rel=1e-9)


def test_degenerate_zonotopes():
    point = Zonotope([1.0, 2.0])
    assert point.area() == 0.0
    np.testing.assert_array_equal(point.vertices(), [[1.0, 2.0]])
    assert point.contains([1.0, 2.0]) and not point.contains([1.0, 2.1])
    zeros = Zonotope([1.0, 2.0], np.zeros((2, 3)))
    assert zeros.area() == 0.0 and zeros.contains([1.0, 2.0]) and not zeros.contains([1.1, 2.0])
    segment = Zonotope([0.0, 0.0], [[1.0, -2.0, 0.0], [1.0, -2.0, 0.0]])  # parallel + zero
    assert segment.area() == 0.0
    np.testing.assert_allclose(segment.vertices(), [[-3.0, -3.0], [3.0, 3.0]])
    np.testing.assert_array_equal(
        segment.contains([[2.9, 2.9], [3.1, 3.1], [0.0, 0.1], [-3.0, -3.0]]),
        [True, False, False, True],
    )
    # Nearly antiparallel after folding (angles 0⁺ and π⁻) are merged as one direction.
    thin = Zonotope([0.0, 0.0], [[1.0, -1.0], [1e-17, 1e-17]])
    assert thin.contains([1.9, 0.0]) and not thin.contains([2.1, 0.0])
    assert thin.area() == pytest.approx(0.0, abs=1e-15)
    with pytest.raises(ValueError, match="2-D"):
        Zonotope(np.zeros(3), np.eye(3)).area()


@pytest.mark.parametrize("kind", ["general", "parallel"])
def test_containment_matches_lp_feasibility(rng, kind):
    checked = 0
    for q in [1, 2, 3, 6, 12]:
        z = random_zonotope(rng, max(q, 5) if kind == "parallel" else q, kind)
        # Points around the set: c + Gβ with β up to 1.3, plus plain random points.
        beta = rng.uniform(-1.3, 1.3, size=(60, z.n_generators))
        pts = np.vstack([z.center + beta @ z.generators.T, z.center + rng.normal(size=(20, 2))])
        got = z.contains(pts)
        assert got.shape == (len(pts),) and got.dtype == bool
        for p, inside in zip(pts, got, strict=True):
            t = gauge(z, p)
            if abs(t - 1.0) < 1e-6:
                continue  # on the boundary up to LP round-off
            assert inside == (t <= 1.0), (q, kind, p, t)
            checked += 1
    assert checked > 300


def test_patch_is_the_exact_polygon(rng):
    z = random_zonotope(rng, 5)
    patch = z.patch(alpha=0.3)
    np.testing.assert_allclose(patch.get_xy()[:-1], z.vertices())
    assert patch.get_alpha() == 0.3


# ------------------------------------------------------------------------------ gauge
def degenerate_zonotope(rng: np.random.Generator, kind: str) -> Zonotope:
    """A segment (parallel, antiparallel and zero generators), a point with zero generators, or a
    point without generators."""
    c = rng.normal(size=2)
    if kind == "segment":
        u = rng.normal(size=2)
        return Zonotope(c, np.outer(u, [1.0, -2.5, 0.0, 0.3]))
    return Zonotope(c, np.zeros((2, 3)) if kind == "zeros" else None)


@pytest.mark.parametrize("kind", ["general", "parallel", "segment", "zeros", "point"])
def test_gauge_matches_the_lp(rng, kind):
    for q in [1, 2, 3, 6, 12]:
        if kind in ("general", "parallel"):
            z = random_zonotope(rng, max(q, 5) if kind == "parallel" else q, kind)
        else:
            z = degenerate_zonotope(rng, kind)
        beta = rng.uniform(-1.5, 1.5, size=(40, z.n_generators))
        pts = np.vstack(
            [z.center + beta @ z.generators.T, z.center + rng.normal(size=(10, 2)), z.center]
        )
        got = z.gauge(pts)
        assert got.shape == (len(pts),)
        expected = np.array([gauge(z, p) for p in pts])
        finite = np.isfinite(expected)
        np.testing.assert_array_equal(np.isfinite(got), finite)
        np.testing.assert_allclose(got[finite], expected[finite], rtol=1e-7, atol=1e-9)
        assert got[-1] == 0.0  # the centre
        if kind in ("general", "parallel", "segment"):
            assert finite[:40].all()  # points of the form c + Gβ are reached by some scaling


def test_gauge_of_degenerate_sets_by_hand():
    segment = Zonotope([1.0, 1.0], [[1.0, -2.0, 0.0], [1.0, -2.0, 0.0]])  # half-length 3·√2
    np.testing.assert_allclose(
        segment.gauge([[1.0, 1.0], [4.0, 4.0], [-0.5, -0.5], [1.0, 1.1], [7.0, 7.0]]),
        [0.0, 1.0, 0.5, np.inf, 2.0],
        rtol=1e-12,
    )
    point = Zonotope([1.0, 2.0])
    assert point.gauge([1.0, 2.0]) == 0.0 and point.gauge([1.0, 2.1]) == np.inf
    zeros = Zonotope([1.0, 2.0], np.zeros((2, 3)))
    np.testing.assert_array_equal(zeros.gauge([[1.0, 2.0], [0.0, 0.0]]), [0.0, np.inf])
    box = Zonotope([0.0, 0.0], [[2.0, 0.0], [0.0, 1.0]])
    assert box.gauge([1.0, 0.5]) == pytest.approx(0.5) and box.gauge([-4.0, 3.0]) == 3.0
    with pytest.raises(ValueError, match="shape"):
        box.gauge([[[1.0, 2.0]]])


def test_gauge_at_most_one_iff_contained(rng):
    checked = 0
    for kind in ["general", "parallel"]:
        for q in [1, 2, 4, 9, 30]:
            z = random_zonotope(rng, max(q, 5) if kind == "parallel" else q, kind)
            beta = rng.uniform(-1.3, 1.3, size=(200, z.n_generators))
            pts = z.center + beta @ z.generators.T
            s = z.gauge(pts)
            clear = np.abs(s - 1.0) > 1e-9  # not on the boundary up to round-off
            np.testing.assert_array_equal((s <= 1.0)[clear], z.contains(pts)[clear])
            checked += int(clear.sum())
    assert checked > 1500


def test_batched_gauge_and_area_equal_the_per_set_ones(rng):
    sets = [random_zonotope(rng, q) for q in [1, 3, 7, 20]] + [
        degenerate_zonotope(rng, k) for k in ["segment", "zeros", "point"]
    ]
    centers, generators = stack_2d(sets)
    assert generators.shape == (7, 2, 20)
    pts = centers + rng.normal(size=(7, 2))
    pts[4] = sets[4].center + 0.7 * sets[4].generators[:, 0]  # on the segment
    np.testing.assert_allclose(
        gauge_2d(centers, generators, pts), [z.gauge(p) for z, p in zip(sets, pts, strict=True)]
    )
    np.testing.assert_allclose(area_2d(generators), [z.area() for z in sets], rtol=1e-12)
    # Broadcasting: 5 sets' generators shared by 3 instances with their own centres and points.
    shared = generators[:5]
    c = rng.normal(size=(3, 5, 2))
    x = c + rng.normal(size=(3, 5, 2))
    got = gauge_2d(c, shared, x)
    assert got.shape == (3, 5)
    for i, k in itertools.product(range(3), range(5)):
        assert got[i, k] == pytest.approx(Zonotope(c[i, k], shared[k]).gauge(x[i, k]), rel=1e-12)
    with pytest.raises(ValueError):
        gauge_2d(np.zeros(3), np.zeros((3, 2)), np.zeros(3))


# ------------------------------------------------------------------------------ fast support
@pytest.mark.parametrize("q", [1, 7, 1000])
def test_sorted_support_equals_the_direct_sum(rng, q):
    g = rng.normal(size=(2, q)) * rng.exponential(size=q)
    if q >= 7:
        g[:, 0] = 0.0  # zero
        g[:, 1] = [2.0, 0.0]  # angle 0
        g[:, 2] = [-3.0, 0.0]  # angle π
        g[:, 3] = [0.0, -1.0]  # angle π/2 after folding
        g[:, 4] = -2.0 * g[:, 5]  # antiparallel pair
    support = SortedSupport2D(g)
    signed_zeros = [[-0.0, 1.0], [0.0, -1.0], [-0.0, -1.0], [1.0, -0.0], [-1.0, -0.0], [-0.0, 0.0]]
    normals = np.stack([-g[1], g[0]], axis=1)[: min(q, 50)]  # directions on the boundary
    d = np.vstack([directions(300), g.T[: min(q, 50)], normals, signed_zeros, np.zeros((1, 2))])
    direct = np.abs(d @ g).sum(axis=1)
    got = support(d)
    np.testing.assert_allclose(got, direct, rtol=1e-10, atol=1e-10 * np.abs(g).sum())
    assert support.total(d.T) == pytest.approx(direct.sum(), rel=1e-10)
    assert support(d[0]) == pytest.approx(direct[0], rel=1e-10)
    with pytest.raises(ValueError):
        SortedSupport2D(np.zeros((3, 4)))
