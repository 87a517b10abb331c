"""Sets with two modes (``selection.unions``): a union's exact area and gauge against shapely on
hand-made sets, the stored parts, and a cluster method with ``union: true`` through the chain."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import shapely
from test_selection_clusters import PARAMS, _ctx, _info

from ped_pipeline.reachability import ReachabilityResult, Zonotope
from ped_pipeline.selection.clusters import (
    RAW,
    ClusterMethodSettings,
    ClusterResources,
    select_cluster,
)
from ped_pipeline.selection.fallback import OK
from ped_pipeline.selection.history import HistoryBank
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.prediction import choose, predict
from ped_pipeline.selection.unions import (
    UNION_PARTS,
    SetUnion,
    UnionResult,
    UnionTable,
    union_areas,
)
from ped_pipeline.trajectories import DT, chunk_tracks

# Two squares of side 2 overlapping in a 1 × 2 strip: A = [0, 2]², B = [1, 3] × [0, 2].
A = Zonotope([1.0, 1.0], np.eye(2))
B = Zonotope([2.0, 1.0], np.eye(2))
# A triangle-free zonotope with oblique generators: a hexagon about (5, 5).
H = Zonotope([5.0, 5.0], [[1.0, 0.0, 0.5], [0.0, 1.0, 0.5]])


def _polygon(z: Zonotope, scale: float = 1.0) -> shapely.Polygon:
    return shapely.Polygon(z.center + scale * (z.vertices() - z.center))


def test_union_area_of_overlapping_squares_counts_the_overlap_once():
    assert union_areas([(A, B)])[0] == pytest.approx(4 + 4 - 2, rel=1e-12)  # 6 m²
    assert SetUnion((A, B)).area() == pytest.approx(6.0, rel=1e-12)
    # disjoint parts add; a part inside another adds nothing; one part is that part
    got = union_areas([(A, H), (A, Zonotope([1.0, 1.0], 0.5 * np.eye(2))), (H,)])
    expected = [_polygon(A).area + _polygon(H).area, 4.0, H.area()]
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    assert _polygon(H).area == pytest.approx(H.area(), rel=1e-12)


def test_a_scaled_union_is_not_lambda_squared_times_its_area():
    # λ = 2, each square about its own centre: [-1, 3]² ∪ [0, 4] × [-1, 3] = [-1, 4] × [-1, 3]
    table = UnionTable.of_sets([(A, B)])
    assert table.areas(2.0)[0] == pytest.approx(5 * 4, rel=1e-12)  # not 2² · 6 = 24
    # λ = 0.5: [0.5, 1.5]² and [1.5, 2.5] × [0.5, 1.5] touch: 1 + 1
    assert table.areas(0.5)[0] == pytest.approx(2.0, rel=1e-12)
    for scale in (0.3, 1.7, 3.1):  # against shapely's union of the scaled polygons, directly
        direct = shapely.union_all([_polygon(A, scale), _polygon(B, scale), _polygon(H, scale)])
        assert UnionTable.of_sets([(A, B, H)]).areas(scale)[0] == pytest.approx(direct.area)
    assert np.isinf(table.areas(np.inf)[0])


def test_a_union_gauge_is_the_smallest_part_gauge():
    union = SetUnion((A, B))
    points = np.array([[2.5, 1.0], [1.5, 1.9], [-1.0, 1.0], [1.0, 1.0]])
    # hand-derived: A's gauge is max(|x − 1|, |y − 1|), B's max(|x − 2|, |y − 1|)
    np.testing.assert_allclose(union.gauge(points), [0.5, 0.9, 2.0, 0.0], atol=1e-12)
    # against shapely: the union scaled by the gauge reaches the point, a little less does not
    for point, g in zip(points[:3], union.gauge(points[:3]), strict=True):
        grown = shapely.union_all([_polygon(A, g), _polygon(B, g)])
        shrunk = shapely.union_all([_polygon(A, 0.99 * g), _polygon(B, 0.99 * g)])
        assert grown.distance(shapely.Point(point)) < 1e-9
        assert not shrunk.covers(shapely.Point(point))
    assert union.contains(points).tolist() == [True, True, False, True]
    outline = union.patch(fill=False).get_path()  # the figures draw the union's outline
    assert shapely.Polygon(outline.vertices[:-1]).area == pytest.approx(6.0)


def test_stored_parts_give_the_same_union_at_every_scale():
    def result(centre):
        sets = [Zonotope(centre + [0.1 * k, 0.0], (1 + 0.2 * k) * H.generators) for k in range(4)]
        return reachable_like(sets)

    union = UnionResult((result(np.array([0.0, 0.0])), result(np.array([1.5, 0.5]))))
    stored = union.encoded(3)
    assert len(stored) == 3 and all(len(step) == 2 for step in stored)
    from_stored = UnionTable.of_encoded(stored)
    from_sets = UnionTable.of_sets([s.parts for s in union.sets[1:4]])
    for scale in (0.5, 1.0, 2.5):
        np.testing.assert_allclose(from_stored.areas(scale), from_sets.areas(scale), rtol=1e-12)
    with pytest.raises(ValueError, match="union_parts: part 0"):
        UnionTable.of_encoded([[[1.0, 2.0, 3.0]]])


def reachable_like(sets):
    """A stand-in ReachabilityResult of the given sets (only what UnionResult reads)."""
    from types import SimpleNamespace

    return SimpleNamespace(sets=sets, T=10, residual_share=1.0, finite=True)


def test_a_union_cluster_method_answers_the_union_of_each_clusters_sets():
    bank = _bank()  # two clusters: the eastward and the northward walkers
    settings = ClusterMethodSettings(n_clusters=2, union=True, raw_space="raw_units")
    ctx = _prepared(bank, settings)
    info = _info(bank, bank.matched[0])
    selection = select_cluster(RAW, info, ctx)
    assert selection.parts is not None and len(selection.parts) == 2
    plain_ctx = _prepared(bank, ClusterMethodSettings(n_clusters=2, raw_space="raw_units"))
    pooled = select_cluster(RAW, info, plain_ctx)
    assert sorted(np.concatenate([p.index for p in selection.parts])) == sorted(pooled.index)

    outcome = choose(info, ctx, _selector, steps=6)
    assert outcome.status == OK and isinstance(outcome.result, UnionResult)
    # each part: the plain chain on that cluster's chunks alone
    parts = [choose(info, ctx, lambda i, c, p=p: p, steps=6).result for p in selection.parts]
    assert all(isinstance(p, ReachabilityResult) for p in parts)
    truth = info.past[-6:, :2] + 0.3
    row = predict(info, RAW, ctx, truth, (None, None, None, None), select=_selector)
    expected_gauge = np.minimum(*(p.gauges(truth)[0] for p in parts))
    np.testing.assert_allclose(row["gauge_per_step"], expected_gauge, rtol=1e-12)
    direct = [
        shapely.union_all([shapely.Polygon(p.sets[k].vertices()) for p in parts]).area
        for k in range(1, 7)
    ]
    np.testing.assert_allclose(row["area_per_step"], direct, rtol=1e-9)
    assert row["inclusion_per_step"] == [bool(g <= 1 + 1e-9) for g in expected_gauge]
    assert len(row[UNION_PARTS]) == 6 and all(len(step) == 2 for step in row[UNION_PARTS])
    # the plain option on the same clusters pools them: one set, no parts
    plain = predict(info, RAW, plain_ctx, truth, (None, None, None, None), select=_selector)
    assert UNION_PARTS not in plain


def _bank() -> HistoryBank:
    """Eight walkers of 100 rows with jittered velocities (sets with area): four eastward at
    y ≈ 0, four northward at x ≈ 50."""
    rng = np.random.default_rng(3)
    rows = []
    for i in range(8):
        east = i < 4
        v = np.array([1.2, 0.0] if east else [0.0, 1.2]) + rng.normal(0, 0.08, (100, 2))
        start = np.array([0.0, 2.0 * i] if east else [50.0 + 2.0 * i, 0.0])
        xy = start + np.cumsum(v, axis=0) * DT
        a = np.gradient(v, DT, axis=0)
        rows.append(
            pd.DataFrame({"intersection": "A", "recording": "A/r", "track_id": f"A/r/P{i}",
                          "frame": np.arange(100), "t": np.arange(100) * DT, "x": xy[:, 0],
                          "y": xy[:, 1], "vx": v[:, 0], "vy": v[:, 1], "ax": a[:, 0],
                          "ay": a[:, 1]})
        )  # fmt: skip
    chunks, _ = chunk_tracks(pd.concat(rows, ignore_index=True))
    return HistoryBank.from_chunks(chunks)


def _prepared(bank, settings: ClusterMethodSettings):
    """The raw cluster method prepared on ``bank``, the matched chunks as history."""
    ctx = _ctx(bank, history="matched")
    resources = ClusterResources(settings={RAW: settings, "transformer_clusters": settings},
                                 cluster_params=PARAMS)  # fmt: skip
    ctx.state[RAW] = methods(resources)[RAW].prepare(ctx)
    return ctx


def _selector(info, ctx):
    return select_cluster(RAW, info, ctx)


def test_a_unions_centre_is_the_mean_of_its_parts_centres():
    # its point forecast: what the centre errors (ADE / FDE) of a union method measure
    parts = (Zonotope(np.array([0.0, 0.0]), np.eye(2)), Zonotope(np.array([4.0, 2.0]), np.eye(2)))
    np.testing.assert_allclose(SetUnion(parts).center, [2.0, 1.0])
