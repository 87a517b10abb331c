"""A frame in one call (``Predictor.predict_frame``) on the SinD sample: equal to the one-at-a-time
path for every method, the encoder's batched forward equal to the single one, short pasts and
deadlines answered with the calibrated physics box and flagged, the cache's bound."""

from __future__ import annotations

import logging
import threading
from dataclasses import replace

import mlflow  # noqa: F401 (project_parameters imports it; its first import runs `uname`)
import numpy as np
import pandas as pd
import pytest
from conftest import SIND, project_parameters
from frame_fixture import sind_predictor

from ped_pipeline.encoder import embed_raw_chunks
from ped_pipeline.predict import Observed, PredictInputError
from ped_pipeline.predict.frame import HistoryCache, history_cache
from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.clusters import MethodState
from ped_pipeline.selection.unions import SetUnion

FEATURES = ["x", "y", "vx", "vy", "ax", "ay"]
DIRECTIONS = np.random.default_rng(0).normal(size=(32, 2))


@pytest.fixture(scope="module")
def predictor(sind_in_process):
    return sind_predictor(sind_in_process, project_parameters("sind", {"raw_dir": str(SIND)}), SIND)


def windows(tracks: pd.DataFrame, n: int, length: int = 60) -> pd.DataFrame:
    """A frame of ``n`` pedestrians: windows of the sample's tracks ending at different times
    and recordings, each with ``length`` rows of its real past (ids ``track@end``)."""
    rows = []
    for track_id, track in tracks.groupby("track_id", sort=True):
        for end in range(length, len(track) + 1, 97):
            rows.append(track.iloc[end - length : end].assign(pedestrian=f"{track_id}@{end}"))
    chosen = np.random.default_rng(1).choice(len(rows), size=n, replace=False)
    return pd.concat([rows[i] for i in chosen])[["pedestrian", "intersection", "t", *FEATURES]]


def observed_of(frame: pd.DataFrame) -> list[Observed]:
    return [
        Observed(p, g[FEATURES].to_numpy()[-50:], g["intersection"].iloc[0])
        for p, g in frame.groupby("pedestrian", sort=False)
    ]


def assert_same_sets(got, expected) -> None:
    for a, b in zip(got.sets, expected.sets, strict=True):
        assert len(a.parts) == len(b.parts)  # a union method's parts, one by one
        for x, y in zip(a.parts, b.parts, strict=True):
            h, g = x.support(DIRECTIONS), y.support(DIRECTIONS)
            np.testing.assert_allclose(h, g, rtol=1e-9, atol=1e-9 * abs(g).max())
            np.testing.assert_allclose(x.center, y.center, rtol=1e-9, atol=1e-9)
        assert a.area == pytest.approx(b.area, rel=1e-9, abs=1e-9)


def test_a_frame_equals_the_one_at_a_time_path_for_every_method(predictor, sind_in_process):
    frame = windows(sind_in_process.tracks, 8)
    methods = list(predictor.methods)
    got = predictor.predict_frame(frame, methods=methods, level=0.9)
    # the same table one pedestrian at a time: the same queries (features derived alike)
    expected = predictor.predict(frame, methods=methods, level=0.9)
    assert len(got) == len(expected) == 8 * len(methods)
    assert {a.status.split(":")[0] for a in expected} >= {"ok", "fallback_history"}
    for a, b in zip(got, expected, strict=True):
        assert a.to_dict(with_sets=False) == b.to_dict(with_sets=False)
        assert a.frame_flag is None
        assert_same_sets(a, b)


def test_a_frame_equals_the_one_at_a_time_path_for_a_union_method(predictor, sind_in_process):
    # the same predictor, its cluster methods answering the union of the 3 nearest clusters' sets
    state = {
        name: replace(s, settings=replace(s.settings, n_clusters=3, union=True))
        if isinstance(s, MethodState)
        else s
        for name, s in predictor.context.state.items()
    }
    union = replace(predictor, context=replace(predictor.context, state=state), _lambda_cache={})
    frame = windows(sind_in_process.tracks, 8)
    methods = ["raw_clusters"]
    got = union.predict_frame(frame, methods=methods, level=0.9)
    expected = union.predict(frame, methods=methods, level=0.9)
    assert all(a.union for a in expected)
    assert any(isinstance(s.zonotope, SetUnion) for a in expected for s in a.sets)
    for a, b in zip(got, expected, strict=True):
        assert a.to_dict(with_sets=False) == b.to_dict(with_sets=False)
        assert_same_sets(a, b)


def test_a_second_frame_reads_the_cached_histories(sind_in_process):
    # chunks as recorded (no per-pedestrian anchor or rotation): the prepared history of a
    # cluster is shared by every pedestrian, so a second frame finds it in the cache
    params = project_parameters(
        "sind",
        {
            "raw_dir": str(SIND),
            "reachability": {"input_anchor": "history"},
            "evaluation": {"cluster_methods": {"rotation": "none"}},
        },
    )
    shared = sind_predictor(sind_in_process, params, SIND)
    frame = windows(sind_in_process.tracks, 8)
    methods = list(shared.methods)
    expected = shared.predict(frame, methods=methods, level=0.9)
    shared.predict_frame(frame, methods=methods, level=0.9)
    cache = history_cache(shared)
    hits = cache.hits
    again = shared.predict_frame(frame, methods=methods, level=0.9)
    assert cache.hits > hits
    for a, b in zip(again, expected, strict=True):
        assert_same_sets(a, b)


def test_the_encoders_batched_forward_equals_the_single_one(predictor, sind_in_process):
    values = np.stack([o.past for o in observed_of(windows(sind_in_process.tracks, 16))])
    padding = np.zeros(values.shape[:2], dtype=bool)
    batched = embed_raw_chunks(predictor.encoder, predictor.normaliser, values, padding)
    for i in range(len(values)):
        one = embed_raw_chunks(predictor.encoder, predictor.normaliser, values[i : i + 1],
                               padding[i : i + 1])  # fmt: skip
        np.testing.assert_allclose(batched[i], one[0], rtol=1e-5, atol=1e-5)


def test_a_short_past_gets_the_calibrated_physics_box_flagged(predictor, sind_in_process):
    frame = windows(sind_in_process.tracks, 3)
    first = frame["pedestrian"].iloc[0]
    short = frame[frame["pedestrian"] == first].iloc[-10:].assign(pedestrian="short")
    answers = predictor.predict_frame(
        pd.concat([frame, short]), methods=["transformer_clusters", "physics"], level=0.9
    )
    assert [a.pedestrian for a in answers][-2:] == ["short", "short"]
    flagged = [a for a in answers if a.frame_flag is not None]
    assert [a.frame_flag for a in flagged] == ["short_past", "short_past"]
    assert {a.status for a in flagged} == {"fallback_physics:short_past"}
    # the box of the physics bound from the same p₀ and v₀, scaled by the physics λ at 0.9
    window = frame[frame["pedestrian"] == first][FEATURES].to_numpy()[-50:]
    [box] = predictor.predict(
        Observed("box", window, short["intersection"].iloc[0]), methods="physics", level=0.9
    )
    for answer in flagged:
        assert answer.level == 0.9 and answer.calibration == box.calibration
        assert answer.to_dict()["frame_flag"] == "short_past"
        assert_same_sets(answer, box)


def test_pedestrians_past_the_deadline_get_the_box_and_are_counted(
    predictor, sind_in_process, caplog
):
    frame = windows(sind_in_process.tracks, 10)
    with caplog.at_level(logging.WARNING, logger="ped_pipeline.predict.frame"):
        answers = predictor.predict_frame(frame, deadline_ms=0.0)
    assert len(answers) == 10
    assert {a.frame_flag for a in answers} == {"deadline"}
    assert {a.status for a in answers} == {"fallback_physics:deadline"}
    assert "10 of 10 pedestrians not reached in 0 ms" in caplog.text
    assert all(a.frame_flag is None for a in predictor.predict_frame(frame, deadline_ms=1e6))


def test_frame_input_errors_name_the_column(predictor, sind_in_process):
    frame = windows(sind_in_process.tracks, 2)
    with pytest.raises(PredictInputError, match="missing columns t"):
        predictor.predict_frame(frame.drop(columns="t"))
    bad = frame.copy()
    bad.loc[bad.index[3], "vx"] = np.nan
    with pytest.raises(PredictInputError, match="NaN/inf value"):
        predictor.predict_frame(bad)


def test_the_cache_keeps_its_byte_bound_and_serves_threads(sind_in_process):
    rng = np.random.default_rng(2)
    histories = [rng.normal(size=(k, 50, 4)).cumsum(axis=1) for k in (20, 30, 40, 50)]
    options = ReachabilityOptions()
    one = HistoryCache().prepared(histories[0], 48, options)
    size = histories[0].nbytes + one.nbytes
    cache = HistoryCache(max_bytes=int(2.5 * size))
    errors = []

    def work():
        try:
            for h in histories * 3:
                assert cache.prepared(h, 48, options).T == len(h) * 49
        except AssertionError as error:  # pragma: no cover - reported below
            errors.append(error)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert 0 < cache.bytes <= cache.max_bytes
    assert cache.prepared(histories[-1], 48, options) is cache.prepared(histories[-1], 48, options)
