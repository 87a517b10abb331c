"""Vertices of many 2-D zonotopes in one call (``vertices_2d``), against a brute-force hull."""

import itertools

import numpy as np
import pytest
import shapely

from ped_pipeline.reachability import Zonotope
from ped_pipeline.reachability.zonotope import stack_2d, vertices_2d


def hull_vertices(center: np.ndarray, generators: np.ndarray) -> np.ndarray:
    """The corners of the convex hull of every c + Σ ±g_i (2^q points), by shapely."""
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=generators.shape[1])))
    points = center + signs @ generators.T
    # corners only: a point within 1e-9 of the line through its neighbours is no corner
    hull = shapely.MultiPoint(points).convex_hull.simplify(1e-9)
    if hull.geom_type == "Point":
        return np.array(hull.coords)
    if hull.geom_type == "LineString":
        return np.array(hull.coords)
    return np.array(hull.exterior.coords)[:-1]


def same_points(a: np.ndarray, b: np.ndarray) -> bool:
    key = lambda p: np.lexsort((np.round(p[:, 1], 9), np.round(p[:, 0], 9)))  # noqa: E731
    return a.shape == b.shape and np.allclose(a[key(a)], b[key(b)], atol=1e-9)


def test_batch_vertices_are_the_hull_of_every_set_padded_or_degenerate() -> None:
    rng = np.random.default_rng(3)
    sets = [Zonotope(rng.normal(size=2), rng.normal(size=(2, q))) for q in (1, 2, 3, 5, 7)]
    sets += [
        Zonotope([1.0, 2.0]),  # a point
        Zonotope([0.0, 0.0], [[1.0, -2.0, 0.0], [1.0, -2.0, 0.0]]),  # a segment (zero padding)
        Zonotope([0.0, 0.0], [[1.0, 0.0, -1.0], [0.0, 1.0, 1e-14]]),  # parallel at 0 and ~π
    ]
    centers, generators = stack_2d(sets)  # zero columns pad the smaller sets
    batch = vertices_2d(centers, generators)
    for z, v in zip(sets, batch, strict=True):
        assert same_points(v, hull_vertices(z.center, z.generators))
        # the one path of Zonotope.vertices (padding changes the sums' round-off only)
        np.testing.assert_allclose(v, z.vertices(), atol=1e-12)
        if len(v) >= 3:  # counter-clockwise: positive shoelace area, equal to the exact area
            x, y = v[:, 0], v[:, 1]
            shoelace = 0.5 * (x @ np.roll(y, -1) - y @ np.roll(x, -1))
            assert shoelace == pytest.approx(z.area(), rel=1e-9)
