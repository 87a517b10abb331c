"""The predictor's default answer (docs/predict.md): calibrated at the run's level, with its fold
and method; the default method the smallest calibrated one on the selection data (checked against
a hand-made gauge table); any intersection served. In process, on the small demo (no Kedro)."""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from ped_pipeline.evaluation.inner_cv import calibrated_mean_areas
from ped_pipeline.predict import PredictInputError
from ped_pipeline.predict.bundle import assemble_bundle
from ped_pipeline.predict.default_method import choose_default_method
from ped_pipeline.predict.predictor import DEFAULT_METHOD, Predictor
from ped_pipeline.predict.result import NO_CALIBRATION_TABLE, UNCALIBRATED
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.settings import with_dt

CONF = Path(__file__).resolve().parents[2] / "conf" / "base"
STEPS = 48
FEATURES = ["x", "y", "vx", "vy", "ax", "ay"]


# ------------------------------------------------------------------ the choice, by hand
def _gauges(areas: dict[str, float], spread: dict[str, float], n: int = 30) -> pd.DataFrame:
    """Two folds of ``n`` one-instance tracks; per method gauges U(0, spread) and a constant
    area; two steps (the choice reads the final one)."""
    rng = np.random.default_rng(7)
    rows = []
    for method, area in areas.items():
        gauges = rng.uniform(0, spread[method], size=(2 * n, 2))
        for i in range(2 * n):
            for step in (1, 2):
                rows.append(
                    {
                        "instance_id": f"i{i}",
                        "track_id": f"t{i}",
                        "base_track": f"t{i}",
                        "fold": str(i // n),
                        "method": method,
                        "step": step,
                        "gauge": gauges[i, step - 1],
                        "area": area,
                    }
                )
    return pd.DataFrame(rows)


def _by_hand(gauges: pd.DataFrame, level: float) -> dict[str, float]:
    """Cross-conformal by hand: fold f's λ is the ⌈(n+1)q⌉-th smallest final-step gauge of the
    other fold; the mean of λ²·area over all instances."""
    final = gauges[gauges["step"] == 2]
    out = {}
    for method, rows in final.groupby("method"):
        areas = []
        for fold, own in rows.groupby("fold"):
            other = np.sort(rows.loc[rows["fold"] != fold, "gauge"].to_numpy())
            lam = other[math.ceil((len(other) + 1) * level) - 1]
            areas += list(lam**2 * own["area"].to_numpy())
        out[method] = float(np.mean(areas))
    return out


def test_the_default_method_is_the_smallest_calibrated_one_on_the_selection_data() -> None:
    gauges = _gauges(
        {"physics": 10.0, "raw_clusters": 1.0, "baseline": 2.0},
        {"physics": 1.0, "raw_clusters": 2.5, "baseline": 2.0},
    )
    expected = _by_hand(gauges, 0.9)
    smallest = min(expected, key=expected.get)
    assert smallest == "raw_clusters"  # the hand-made table is made so

    choice = choose_default_method(gauges, 0.9, resamples=50)
    assert choice.method == smallest and choice.level == 0.9
    table = choice.table.set_index("method")
    for method, area in expected.items():
        assert table.loc[method, "mean_area"] == pytest.approx(area, rel=1e-12)
        assert table.loc[method, "ratio_to_box"] == pytest.approx(
            area / expected["physics"], rel=1e-12
        )
    assert table["default"].sum() == 1 and table.loc[smallest, "default"]
    assert list(choice.table["method"])[0] == smallest  # smallest first
    record = choice.record()
    assert record["method"] == smallest and len(record["table"]) == 3
    # the same number the tune objective reads
    tune = calibrated_mean_areas(gauges[gauges["method"] == smallest], [0.9])
    assert tune["mean_area"].iloc[0] == pytest.approx(expected[smallest], rel=1e-12)


def test_the_box_is_the_default_when_nothing_beats_it() -> None:
    gauges = _gauges(
        {"physics": 1.0, "raw_clusters": 1.0, "baseline": 3.0},
        {"physics": 1.0, "raw_clusters": 1.0, "baseline": 1.0},
    )
    expected = _by_hand(gauges, 0.9)
    assert expected["raw_clusters"] >= expected["physics"] or np.isclose(
        expected["raw_clusters"], expected["physics"]
    )
    assert choose_default_method(gauges, 0.9, resamples=20).method == "physics"
    assert choose_default_method(gauges.iloc[:0], 0.9).method == "physics"


# ------------------------------------------------------------------ the answers
def _lambdas(methods: list[str], levels: list[float]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "method": m,
                "level": q,
                "step": k,
                "fold": "validation",
                "n": 100,
                "rank": 96,
                "lambda": 1.0 + q,
            }
            for m in methods
            for q in levels
            for k in range(1, STEPS + 1)
        ]
    )


@pytest.fixture(scope="module")
def bundle(demo_in_process):
    """A predictor folder's content for the small demo (no encoder; the physics bound's λ and
    the baseline's at 0.9 and 0.95; the default method ``baseline``)."""
    params = {}
    for stage in ("reachability", "cluster", "evaluation", "embed", "predict"):
        params |= yaml.safe_load((CONF / f"parameters_{stage}.yml").read_text())
    params["cluster"]["hdbscan"]["min_samples"] = 5  # clusters in the small demo's history
    d = demo_in_process
    chunk_labels = pd.DataFrame({"chunk_id": d.chunks["chunk_id"].unique(), "label": "unavailable"})
    return assemble_bundle(
        chunks=d.chunks,
        track_split=d.track_split,
        chunk_labels=chunk_labels,
        instances=build_instances(d.tracks),
        regions={},
        parameters={
            "reachability": with_dt(params["reachability"], 0.1001),
            "cluster": params["cluster"],
            "evaluation": params["evaluation"],
            "embed": params["embed"],
            "predict": params["predict"],
            "intersections": [],
        },
        calibration=_lambdas(["physics", "baseline"], [0.9, 0.95]),
        default_method={"method": "baseline", "level": 0.95, "table": []},
    )


@pytest.fixture(scope="module")
def observed(demo_in_process):
    """The first complete chunk of a demo track: its observed samples."""
    chunks = demo_in_process.chunks
    first = chunks[chunks["chunk_id"] == chunks["chunk_id"].iloc[0]]
    return first[FEATURES].to_numpy()[-50:], str(first["intersection"].iloc[0])


def test_the_default_answer_carries_its_level_fold_and_method(bundle, observed) -> None:
    predictor = Predictor.from_bundle(bundle)
    past, place = observed
    assert predictor.level == 0.95 and predictor.default_method == "baseline"
    [answer] = predictor.predict(past, intersection=place)
    assert answer.method == "baseline" and answer.level == 0.95 and answer.fold == "validation"
    assert answer.calibration == "calibrated to 0.95 (split conformal, fold validation)"
    assert not answer.new_intersection
    as_json = answer.to_dict(with_sets=False)
    assert (as_json["level"], as_json["fold"], as_json["method"]) == (
        0.95,
        "validation",
        "baseline",
    )

    [raw] = predictor.predict(past, intersection=place, level="none")
    assert raw.level is None and raw.fold is None and raw.calibration == UNCALIBRATED
    for k, (a, b) in enumerate(zip(raw.sets, answer.sets, strict=True), start=1):
        assert b.area == pytest.approx(1.95**2 * a.area, rel=1e-9), k
    [other] = predictor.predict(past, intersection=place, methods="physics", level="0.9")
    assert other.level == 0.9 and other.method == "physics"
    with pytest.raises(PredictInputError, match='calibrated levels: 0.9, 0.95 \\(or level="none"'):
        predictor.predict(past, intersection=place, level=0.99)
    with pytest.raises(PredictInputError, match='raw_clusters has no λ at level 0.95.*"none"'):
        predictor.predict(past, intersection=place, methods="raw_clusters")


def test_a_run_without_lambda_table_answers_uncalibrated_and_says_so(bundle, observed) -> None:
    predictor = Predictor.from_bundle(replace(bundle, calibration=None))
    [answer] = predictor.predict(observed[0], intersection=observed[1])
    assert answer.level is None and answer.calibration == NO_CALIBRATION_TABLE
    assert not predictor.calibrated


def test_an_older_folder_answers_with_the_former_default_and_says_so(
    bundle, observed, caplog
) -> None:
    with caplog.at_level(logging.WARNING, "ped_pipeline.predict.predictor"):
        predictor = Predictor.from_bundle(replace(bundle, default_method=None))
    assert predictor.default_method == DEFAULT_METHOD == "transformer_clusters"
    assert not predictor.default_recorded
    assert "records no default method" in caplog.text


def test_a_new_intersection_is_served_with_fallbacks_and_flagged(bundle, observed) -> None:
    predictor = Predictor.from_bundle(bundle)
    past, _ = observed
    answers = predictor.predict(
        past, intersection="Xian", methods=["baseline", "raw_clusters", "physics"], level="none"
    )
    by_method = {a.method: a for a in answers}
    assert all(a.new_intersection and a.intersection == "Xian" for a in answers)
    assert by_method["baseline"].status == "fallback_physics:no_own_intersection_history"
    assert by_method["raw_clusters"].status == "ok"  # relative frame: other places' history
    assert by_method["physics"].status == "ok"
    assert all(len(a.sets) == STEPS for a in answers)
    assert by_method["raw_clusters"].to_dict(with_sets=False)["new_intersection"] is True
    # the position check is for known intersections only: a new one has no recorded area
    far = past + np.array([5e4, 5e4, 0, 0, 0, 0])
    [boxed] = predictor.predict(far, intersection="Xian", methods="physics")
    assert boxed.new_intersection and boxed.level == 0.95
    with pytest.raises(PredictInputError, match="outside intersection"):
        predictor.predict(far, intersection=observed[1])


def test_the_level_must_be_one_the_calibration_holds() -> None:
    from pydantic import ValidationError

    from ped_pipeline.errors import UserError
    from ped_pipeline.predict.settings import PredictSettings
    from ped_pipeline.schema import Parameters

    PredictSettings(level=0.95).check_level([0.9, 0.95, 0.99])
    with pytest.raises(UserError, match=r"predict.level 0.8 is not one of calibration.levels"):
        PredictSettings(level=0.8).check_level([0.9, 0.95, 0.99])
    with pytest.raises(ValidationError, match="predict.level 0.8"):  # before any run
        Parameters.model_validate({"predict": {"level": 0.8}})
    with pytest.raises(UserError, match=r"predict.level must lie in \(0, 1\)"):
        PredictSettings(level=1.5)
