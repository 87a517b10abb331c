"""Cluster selectors on hand-made data: settings, the k-nearest-clusters rule, threshold, filters,
rotation, and the guard against a stage index that holds test tracks."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.clustering import build_index, raw_vectors
from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.clusters import (
    BEYOND_THRESHOLD,
    FILTERED_OUT,
    RAW,
    ClusterMethodSettings,
    ClusterResources,
    FittedSpace,
    method_settings,
    nearest_clusters,
    prepare_space,
    select_cluster,
)
from ped_pipeline.selection.context import FoldContext, InstanceInfo
from ped_pipeline.selection.history import HistoryBank, heading, wrap_angle
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.settings import METHOD_NAMES, SelectionSettings
from ped_pipeline.trajectories import DT, chunk_tracks


def test_settings_validate_and_overrides_apply():
    settings = method_settings({"n_clusters": 2, "overrides": {RAW: {"rotation": "heading"}}})
    assert settings[RAW] == ClusterMethodSettings(n_clusters=2, rotation="heading")
    assert settings["transformer_clusters"].rotation == "none"
    for bad, match in (
        ({"n_clusters": 0}, "n_clusters"),
        ({"rotation": "left"}, "rotation"),
        ({"raw_space": "metres"}, "raw_space"),
        ({"location_filter": [[1, 0]]}, "location_filter"),
        ({"heading_tolerance": -1}, "heading_tolerance"),
        ({"k": 3}, "unknown parameter evaluation.cluster_methods.k"),
        ({"overrides": {"baseline": {}}}, "unknown methods"),
    ):
        with pytest.raises(ValueError, match=match):
            method_settings(bad)


def test_the_method_table_holds_every_known_method_and_settings_need_no_import():
    assert set(methods()) == set(METHOD_NAMES)
    assert SelectionSettings(methods=("raw_clusters", "physics")).methods[0] == RAW
    with pytest.raises(ValueError, match="unknown methods \\['raw_cluster'\\]"):
        SelectionSettings(methods=("raw_cluster",)).validate()


def _space(threshold: float | None) -> FittedSpace:
    """Three clusters on a line: 0 at x≈0, 1 at x≈5, 2 at x≈10 (4 members each), 2-d."""
    centres = np.repeat([0.0, 5.0, 10.0], 4)
    vectors = np.column_stack([centres + np.tile([0, 0.1, 0.2, 0.3], 3), np.zeros(12)])
    labels = np.repeat([0, 1, 2], 4)
    index = build_index([f"c{i}" for i in range(12)], vectors, labels, n_trees=4)
    index.threshold = threshold
    members = {c: np.flatnonzero(labels == c) for c in range(3)}
    return FittedSpace("raw", "test", index=index, members=members, item_vectors=vectors)


def test_nearest_clusters_orders_by_nearest_member_and_respects_the_threshold():
    space = _space(threshold=None)
    assert nearest_clusters(space, np.array([4.0, 0.0]), 1) == [1]
    assert nearest_clusters(space, np.array([4.0, 0.0]), 2) == [1, 0]
    assert nearest_clusters(space, np.array([9.0, 0.0]), 3) == [2, 1, 0]
    space = _space(threshold=4.5)
    assert nearest_clusters(space, np.array([1.0, 0.0]), 3) == [0, 1]  # cluster 2 is 8.8 away
    assert nearest_clusters(space, np.array([20.0, 0.0]), 2) == []  # beyond: the fallback


def _bank() -> HistoryBank:
    """Six walkers of 100 rows: three eastward at y = 0, three northward at x = 50."""
    rows = []
    for i in range(6):
        t = np.arange(100) * DT
        east = i < 3
        vx, vy = (1.2, 0.0) if east else (0.0, 1.2)
        x0, y0 = (0.0, 2.0 * i) if east else (50.0 + 2.0 * i, 0.0)
        rows.append(
            pd.DataFrame(
                {
                    "intersection": "A",
                    "recording": "A/r",
                    "track_id": f"A/r/P{i}",
                    "frame": np.arange(100),
                    "t": t,
                    "x": x0 + vx * t,
                    "y": y0 + vy * t,
                    "vx": vx,
                    "vy": vy,
                    "ax": 0.0,
                    "ay": 0.0,
                }
            )
        )
    chunks, _ = chunk_tracks(pd.concat(rows, ignore_index=True))
    return HistoryBank.from_chunks(chunks)


def _info(bank: HistoryBank, past: np.ndarray) -> InstanceInfo:
    return InstanceInfo(
        index=0,
        instance_id="q",
        chunk_id="A/r/Q#0",
        intersection="A",
        track_id="A/r/Q",
        fold=0,
        p0=past[-1, :2],
        v0=past[-1, 2:4],
        past=past,
        label="unknown",
        heading=float(heading(past)),
    )


def _ctx(bank: HistoryBank, history: str = "continuation") -> FoldContext:
    return FoldContext(
        fold=0,
        bank=bank,
        settings=SelectionSettings(methods=(RAW,), history=history),
        options=ReachabilityOptions(),
    )


def _prepared(bank, settings: ClusterMethodSettings, cluster_params: dict) -> FoldContext:
    ctx = _ctx(bank)
    resources = ClusterResources(
        settings={RAW: settings, "transformer_clusters": settings}, cluster_params=cluster_params
    )
    ctx.state[RAW] = methods(resources)[RAW].prepare(ctx)
    assert resources.fold_log[-1]["method"] == RAW  # the table's prepare used these resources
    return ctx


PARAMS = {
    "hdbscan": {"min_cluster_size": 2, "min_samples": 2, "copy": True},
    "threshold": {"rule": "none", "percentile": 99.0, "fixed_value": 3.0},
}


def test_selection_rotates_to_the_heading_and_filters():
    bank = _bank()  # 12 full chunks: rows 0..49 and 50..99 of each walker
    ctx = _prepared(bank, ClusterMethodSettings(rotation="heading"), PARAMS)
    east = bank.matched[0].copy()
    turned = east.copy()  # an eastward chunk turned to walk 45° north-east
    turned[:, 2:4] = 1.2 * np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])
    selection = select_cluster(RAW, _info(bank, turned), ctx)
    chosen = selection.index
    assert len(chosen) and (bank.intersection[chosen] == "A").all()
    reference = heading(bank.matched[chosen], at="end")  # continuation starts where matched ends
    assert np.allclose(selection.rotation, wrap_angle(np.pi / 4 - reference))

    sideways = east.copy()  # among the eastward walkers, but heading north
    sideways[:, 2:4] = (0.0, 1.2)
    loose = _prepared(
        bank, ClusterMethodSettings(heading_tolerance=np.pi, raw_space="raw_units"), PARAMS
    )
    kept = select_cluster(RAW, _info(bank, sideways), loose).index
    assert np.allclose(heading(bank.matched[kept], at="end"), 0.0)  # the eastward cluster
    tight = _prepared(
        bank, ClusterMethodSettings(heading_tolerance=0.1, raw_space="raw_units"), PARAMS
    )
    assert select_cluster(RAW, _info(bank, sideways), tight).reason == FILTERED_OUT

    far = _prepared(bank, ClusterMethodSettings(location_filter=((0.5, 0.0), (0.0, 0.5))), PARAMS)
    remote = east.copy()
    remote[:, 0] += 500.0  # through no chunk of the bank
    assert select_cluster(RAW, _info(bank, remote), far).reason in (FILTERED_OUT, BEYOND_THRESHOLD)


def test_the_query_of_an_observed_chunk_is_its_history_vector():
    bank = _bank()
    ctx = _prepared(bank, ClusterMethodSettings(), PARAMS)
    space = ctx.state[RAW].space
    vectors = space.standardiser.transform(raw_vectors(bank.matched))
    assert space.source == "fitted on the fold"
    for i in (0, 5, 11):  # a bank chunk observed as a pedestrian's past: the same vector, exactly
        assert np.array_equal(space.query(_info(bank, bank.matched[i])), vectors[i])


def test_a_query_beyond_the_threshold_takes_the_fallback():
    bank = _bank()
    params = {**PARAMS, "threshold": {"rule": "fixed", "percentile": 99.0, "fixed_value": 1.0}}
    ctx = _prepared(bank, ClusterMethodSettings(raw_space="raw_units"), params)
    remote = bank.matched[0].copy()
    remote[:, :2] += 1000.0
    assert select_cluster(RAW, _info(bank, remote), ctx).reason == BEYOND_THRESHOLD
    assert select_cluster(RAW, _info(bank, bank.matched[0]), ctx).index is not None


def test_a_stage_index_holding_test_tracks_is_refused():
    bank = _bank()
    vectors = bank.matched[:, :, :6].mean(axis=1)
    index = build_index(bank.chunk_id, vectors, np.zeros(len(bank), dtype=int), n_trees=2)
    resources = ClusterResources(
        stage_indexes={"raw": index},
        use_stage=True,
        test_tracks=frozenset({"A/r/P0"}),
    )
    with pytest.raises(ValueError, match="test tracks"):
        prepare_space("raw", _ctx(bank), resources)
