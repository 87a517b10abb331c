"""A frame in one call (``Predictor.predict_frame``) on the SinD sample: equal to the one-at-a-time
path for every method, the encoder's batched forward equal to the single one, short pasts and
deadlines answered with the calibrated physics box and flagged, the cache's bound; the live
context in the answers and Mondrian λ by the pedestrian's group."""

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
from ped_pipeline.encoder.embed import PACKED_LINEAR, is_packed
from ped_pipeline.evaluation.adaptive import difficulty_features, fit_fold_difficulties
from ped_pipeline.evaluation.calibration import AdaptiveSettings
from ped_pipeline.predict import Observed, PredictInputError
from ped_pipeline.predict.frame import HistoryCache, history_cache
from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.clusters import MethodState
from ped_pipeline.selection.instances import build_instances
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
    assert is_packed(predictor.encoder) == PACKED_LINEAR  # its inference copy, made at load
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


def test_live_signal_columns_reach_the_answers_context(predictor, sind_in_process):
    frame = windows(sind_in_process.tracks, 3)
    first, second, third = frame["pedestrian"].unique()
    frame = frame.assign(signal_state=None, signal_age_s=np.nan)
    frame.loc[frame["pedestrian"] == first, ["signal_state", "signal_age_s"]] = ["green", 3.5]
    frame.loc[frame["pedestrian"] == second, "signal_state"] = 0  # SinD's code for red
    for answers in (
        predictor.predict_frame(frame, methods="physics", level=0.9),
        predictor.predict(frame, methods="physics", level=0.9),
    ):
        context = {a.pedestrian: a.to_dict(with_sets=False)["context"] for a in answers}
        assert (context[first]["signal_state"], context[first]["signal_age_s"]) == ("green", 3.5)
        assert (context[second]["signal_state"], context[second]["signal_age_s"]) == ("red", None)
        assert context[third]["signal_state"] == "unknown"
        for who, past in frame.groupby("pedestrian"):
            speed = np.hypot(*past[["vx", "vy"]].to_numpy()[-1])
            expected = "walking" if speed >= 0.3 else "standing"  # context.standing_speed
            assert context[who]["motion"] == expected
    without = predictor.predict_frame(frame.drop(columns=["signal_state", "signal_age_s"]))
    assert {a.context["signal_state"] for a in without} == {"unknown"}
    bad = frame.assign(signal_state="blue")
    with pytest.raises(PredictInputError, match=f"pedestrian {first}, last row: signal_state"):
        predictor.predict_frame(bad)


def test_mondrian_answers_scale_by_the_pedestrians_group(predictor, sind_in_process):
    frame = windows(sind_in_process.tracks, 4).assign(signal_state="green")
    steps = np.arange(1, 49)
    groups = {"green/walking": (2.0, False), "green/standing": (3.0, True)}
    table = pd.concat(
        pd.DataFrame({"group": g, "method": "physics", "level": 0.9, "step": steps,
                      "fold": "all", "n": 60, "rank": 55, "lambda": base + steps / 48,
                      "fallback": fell_back})
        for g, (base, fell_back) in groups.items()
    )  # fmt: skip
    mondrian = replace(
        predictor, mondrian=table, mondrian_columns=("signal_state", "motion"), _lambda_cache={}
    )
    raw = {a.pedestrian: a for a in predictor.predict_frame(frame, methods="physics", level="none")}
    seen = set()
    for answer in mondrian.predict_frame(frame, methods="physics", level=0.9):
        group = f"green/{answer.context['motion']}"
        seen.add(group)
        base, fell_back = groups[group]
        assert f"Mondrian λ of context group {group}" in answer.calibration
        assert ("too few" in answer.calibration) == fell_back
        for got, unscaled in zip(answer.sets, raw[answer.pedestrian].sets, strict=True):
            np.testing.assert_allclose(
                got.zonotope.generators, (base + got.step / 48) * unscaled.zonotope.generators
            )
    assert seen == set(groups)  # both groups, the Mondrian λ and the fallback one
    unseen = mondrian.predict_frame(frame.assign(signal_state="red"), methods="physics", level=0.9)
    assert all("pooled λ: context group red/" in a.calibration for a in unseen)


def test_context_clusters_groups_queries_by_their_live_context(
    sind_in_process, sind_root, sind_chunk_context
):
    params = project_parameters("sind", {"raw_dir": str(sind_root)})
    predictor = sind_predictor(sind_in_process, params, sind_root, sind_chunk_context)
    assert "context_clusters" in predictor.methods
    frame = windows(sind_in_process.tracks, 8)
    unknown = predictor.predict_frame(frame, methods="context_clusters", level=0.9)
    # no live signal: every key with the signal is skipped, the first for unknown context
    assert all(a.fallback_reason == "unknown_context" for a in unknown)
    assert {a.context["signal_state"] for a in unknown} == {"unknown"}
    given = frame.assign(signal_state="green")
    known = predictor.predict_frame(given, methods="context_clusters", level=0.9)
    assert "unknown_context" not in {a.fallback_reason for a in known}
    assert "ok" in {a.status for a in known}  # served under the full key
    single = predictor.predict(given, methods="context_clusters", level=0.9)
    for a, b in zip(known, single, strict=True):  # the frame path equals the one-at-a-time one
        assert a.to_dict(with_sets=False) == b.to_dict(with_sets=False)
        assert_same_sets(a, b)


def test_learned_centre_is_the_box_moved_onto_the_forecast(predictor, sind_in_process):
    frame = windows(sind_in_process.tracks, 4)
    both = predictor.predict_frame(frame, methods=["physics", "learned_centre"], level="none")
    windows_of = [
        g[FEATURES].to_numpy()[-50:, :2] for _, g in frame.groupby("pedestrian", sort=False)
    ]
    forecast = predictor.forecast.predict(np.stack(windows_of))  # (4, 48, 2) displacements
    for i, (box, centred) in enumerate(zip(both[::2], both[1::2], strict=True)):
        assert (box.method, centred.method, centred.status) == ("physics", "learned_centre", "ok")
        p0 = windows_of[i][-1]
        for k, (b, c) in enumerate(zip(box.sets, centred.sets, strict=True)):
            np.testing.assert_array_equal(c.zonotope.generators, b.zonotope.generators)
            np.testing.assert_allclose(c.zonotope.center, p0 + forecast[i, k], atol=1e-12)


def test_adaptive_answers_scale_the_base_sets_by_lambda_times_difficulty(
    sind_in_process, sind_root, sind_chunk_context
):
    params = project_parameters("sind", {"raw_dir": str(sind_root)})
    train = sind_in_process.track_split.query("split == 'train'")["track_id"]
    instances = build_instances(sind_in_process.tracks, None)
    settings = AdaptiveSettings(enabled=True, quantiles=(0.5,), exponents=(1.0,))
    model = fit_fold_difficulties(
        instances,
        sind_in_process.chunks,
        sind_chunk_context,
        {"validation": set(train)},
        settings=settings,
        dt=params["dt"],
    )["validation"]
    predictor = sind_predictor(sind_in_process, params, sind_root, difficulty=model)
    assert {"physics_adaptive", "raw_clusters_adaptive"} <= set(predictor.methods)
    frame = windows(sind_in_process.tracks, 4)
    names = ["physics", "physics_adaptive", "raw_clusters", "raw_clusters_adaptive"]
    raw = predictor.predict_frame(frame, methods=["physics", "raw_clusters"], level="none")
    got = predictor.predict_frame(frame, methods=names, level=0.9)
    single = predictor.predict(frame, methods=names, level=0.9)
    for a, b in zip(got, single, strict=True):  # the frame path equals the one-at-a-time one
        assert a.to_dict(with_sets=False) == b.to_dict(with_sets=False)
        assert_same_sets(a, b)
    # an adaptive method alone selects as its base does (labeling reads the oracle's labels)
    plain = predictor.predict_frame(frame, methods="labeling", level=0.9)
    alone = predictor.predict_frame(frame, methods="labeling_adaptive", level=0.9)
    assert [(a.status, a.k) for a in alone] == [(a.status, a.k) for a in plain]
    assert "ok" in {a.status for a in plain}
    # d_k(x) of each window, from the model on its features (positions and live context)
    for p, (who, rows) in enumerate(frame.groupby("pedestrian", sort=False)):
        answers = {a.method: a for a in got[4 * p : 4 * p + 4]}
        live = {**answers["physics"].context, "chunk_id": who}
        values = {who: rows[FEATURES].to_numpy()[-50:]}
        table = pd.DataFrame({"instance_id": [who], "chunk_id": [who]})
        d = model.predict(
            difficulty_features(table, values, pd.DataFrame([live]), settings, params["dt"])
        )[0]
        for name in ("physics", "raw_clusters"):
            plain, adaptive = raw[2 * p + (name == "raw_clusters")], answers[f"{name}_adaptive"]
            assert plain.method == name and "adaptive" in adaptive.calibration
            for k, (u, s) in enumerate(zip(plain.sets, adaptive.sets, strict=True), start=1):
                factor = (2.0 + k / 48) * d[k - 1]
                np.testing.assert_allclose(s.zonotope.generators, factor * u.zonotope.generators)
