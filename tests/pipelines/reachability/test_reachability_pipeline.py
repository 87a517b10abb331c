"""The reachability pipeline on the SinD sample (in-memory catalog, SequentialRunner), and its nodes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from kedro.io import DataCatalog, MemoryDataset
from kedro.runner import SequentialRunner

from ped_pipeline.demo.intersection import Geometry, regions_geojson
from ped_pipeline.pipelines import method_resources
from ped_pipeline.pipelines.method_resources.nodes import assemble_method_resources
from ped_pipeline.pipelines.reachability import create_pipeline
from ped_pipeline.pipelines.reachability.nodes import (
    build_intersection_regions,
    calibrate_methods,
    fit_calibration_difficulty,
    summarise_reachable_sets,
)
from ped_pipeline.reachability.zonotope import GAUGE_INSIDE_TOL
from ped_pipeline.selection.engine import calibration_plan, plan_folds
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.trajectories import (
    DT,
    base_track_ids,
    chunk_tracks,
    drop_stationary,
    ingest_recordings,
    split_tracks,
)
from ped_pipeline.trajectories.context import CONTEXT_COLUMNS

ROOT = Path(__file__).resolve().parents[3]
CLUSTER_METHOD_INPUTS = (
    "embeddings",
    "raw_feature_standardiser",
    "raw_cluster_index",
    "transformer_cluster_index",
    "params:cluster",
    "params:train",
)
EVALUATION = yaml.safe_load((ROOT / "conf" / "base" / "parameters_evaluation.yml").read_text())
CALIBRATION = yaml.safe_load((ROOT / "conf" / "base" / "parameters_calibration.yml").read_text())
SIND = ROOT / "data" / "sind" / "01_raw"
CALIBRATION_OUTPUTS = (
    "calibration",
    "calibration_summary",
    "calibration_summary_markdown",
    "calibration_metrics",
    "calibration_figure",
    "table_i_calibrated",
    "table_i_calibrated_markdown",
)


def _sample() -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    recordings = {
        p.parent.relative_to(SIND).as_posix(): p.read_text
        for p in sorted(SIND.rglob("Ped_smoothed_tracks.csv"))
    }
    tracks, _, _ = ingest_recordings(recordings)
    tracks, _ = drop_stationary(tracks, "both", None)
    chunks, _ = chunk_tracks(tracks)
    split = split_tracks(
        chunks.drop_duplicates("track_id"),
        {"train": 0.7, "validation": 0.2, "test": 0.1},
        42,
        ["Tianjin/scenarios/*"],
    )
    return tracks, chunks, split


class KeptDataset(MemoryDataset):
    """A MemoryDataset the runner does not release, so the test can read every output."""

    def _release(self) -> None:
        pass


def _params(**overrides) -> dict:
    params = yaml.safe_load((ROOT / "conf" / "base" / "parameters_reachability.yml").read_text())[
        "reachability"
    ]
    params.update(progress=False, **overrides)
    return params


def _resources(params: dict):
    """The ``method_resources`` of ``params`` (reachability) with no tables: what the nodes that
    only read the settings need."""
    empty = pd.DataFrame()
    return assemble_method_resources(
        *(empty,) * 4, *("unused",) * 4, params, {}, {}, EVALUATION["evaluation"], DT
    )


def _run_stage(**overrides) -> dict:
    """The reachability pipeline on the SinD sample (Changchun + Chongqing, no cluster method)."""
    tracks, chunks, split = _sample()
    intersections = {
        "Changchun": {
            "map": "Changchun/Changchun_Pudong.osm",
            "regions": str(ROOT / "conf" / "sind" / "regions" / "Changchun.geojson"),
        },
        "Chongqing": {"map": "Chongqing/NR_ll2.osm"},
        "Tianjin": {"map": "Tianjin/mapfile-Tianjin.osm"},
    }
    params = _params(
        intersections=["Changchun", "Chongqing"],
        n_jobs=2,
        methods=["baseline", "labeling", "physics"],
        **overrides,
    )
    catalog = DataCatalog(
        {
            "tracks": MemoryDataset(tracks),
            "chunks": MemoryDataset(chunks),
            "track_split": MemoryDataset(split),
            "params:intersections": MemoryDataset(intersections),
            "params:raw_dir": MemoryDataset(str(SIND)),
            "params:reachability": MemoryDataset(params),
            "params:reachability.steps": MemoryDataset(params["steps"]),
            "params:chunking.chunk_length": MemoryDataset(50),
            # no context known (every instance "unknown": one group for coverage by context)
            "chunk_context": MemoryDataset(pd.DataFrame(columns=list(CONTEXT_COLUMNS))),
            "params:reachability.regions": MemoryDataset(params["regions"]),
            "params:dt": MemoryDataset(DT),
            # Inputs of the cluster methods, which these methods never read.
            **{name: MemoryDataset("unused") for name in CLUSTER_METHOD_INPUTS},
            "params:evaluation": MemoryDataset(EVALUATION["evaluation"]),
            "params:calibration": MemoryDataset({**CALIBRATION["calibration"], "resamples": 50}),
        }
    )
    for name in (
        "intersection_regions",
        "chunk_labels",
        "reachability_instances",
        "method_resources",
        "reachable_sets",
        "calibration_sets",
        "reachability_summary",
        "reachability_summary_table",
        "reachability_summary_markdown",
        "reachability_metrics",
        *CALIBRATION_OUTPUTS,
    ):
        catalog[name] = KeptDataset()
    SequentialRunner().run(create_pipeline() + method_resources.create_pipeline(), catalog)
    return {
        name: catalog.load(name)
        for name in (
            "intersection_regions",
            "chunk_labels",
            "reachable_sets",
            "reachability_summary",
            "reachability_metrics",
            "reachability_summary_markdown",
            "reachability_instances",
            "method_resources",
            "calibration_sets",
            *CALIBRATION_OUTPUTS,
        )
    } | {"track_split": split}


@pytest.fixture(scope="module")
def cv_run():
    return _run_stage(cv_folds=10)


def test_every_instance_served_by_every_method_or_a_recorded_fallback(cv_run):
    results = cv_run["reachable_sets"]
    assert len(results) == 386 * 3
    methods = results.groupby("instance_id")["method"].apply(lambda m: ",".join(sorted(m)))
    assert (methods == "baseline,labeling,physics").all()
    status = results["status"]
    assert (status.eq("ok") | status.str.match(r"fallback_(history|physics):\w+")).all()
    assert results.loc[status.ne("ok"), "fallback_reason"].notna().all()
    assert (
        results["area_per_step"].map(len).eq(48).all()
        and results["inclusion_per_step"].map(len).eq(48).all()
    )
    phys = results[results["method"] == "physics"]
    # docs/method.md §8, causal v₀ (the default ingest.kinematics)
    assert phys["included_final"].sum() == 383 and round(phys["final_area"].mean(), 3) == 167.363


def test_gauge_per_step_is_inclusion_per_step_for_every_row(cv_run):
    """gauge ≤ 1 ⇔ inside, on every step of every row, fallbacks (the delivered set's) included."""
    results = cv_run["reachable_sets"]
    gauge = np.stack(results["gauge_per_step"].to_numpy())
    inside = np.stack(results["inclusion_per_step"].to_numpy())
    assert gauge.shape == (386 * 3, 48) and (gauge >= 0).all()
    assert np.array_equal(gauge <= 1.0 + GAUGE_INSIDE_TOL, inside)
    # a fallback to the physics bound carries exactly the physics row's gauges
    fell = results[results["status"].str.startswith("fallback_physics")]
    phys = results[results["method"] == "physics"].set_index("instance_id")["gauge_per_step"]
    for row in fell.itertuples():
        assert list(row.gauge_per_step) == list(phys[row.instance_id])


def test_calibration_outputs_of_a_cv_run(cv_run):
    lambdas = cv_run["calibration"]
    assert set(lambdas["fold"]) == {str(f) for f in range(10)} | {"all"}
    assert set(lambdas["method"]) == {"baseline", "labeling", "physics"}
    assert set(lambdas["level"]) == {0.90, 0.95, 0.99} and set(lambdas["step"]) == set(range(1, 49))
    # fold "all": the ⌈(N+1)q⌉-th smallest of all 386 out-of-fold gauges (no interpolation)
    results = cv_run["reachable_sets"]
    final = np.sort([g[-1] for g in results.loc[results["method"] == "physics", "gauge_per_step"]])
    at = lambdas.query("method == 'physics' and step == 48 and fold == 'all'").set_index("level")
    for q, rank in ((0.90, 349), (0.95, 368), (0.99, 384)):  # ⌈387·q⌉: 348.3, 367.65, 383.13
        assert at.loc[q, "lambda"] == final[rank - 1]
    summary = cv_run["calibration_summary"]
    assert len(summary) == 3 * 3 * 48
    final_rows = summary[summary["step"] == 48]
    assert final_rows["coverage"].between(0.88, 1.0).all()
    assert (final_rows["coverage_low"] <= final_rows["coverage_high"]).all()
    ref = final_rows[final_rows["method"] == "physics"]["area_ratio_to_physics"]
    assert np.allclose(ref, 1.0)
    metrics = cv_run["calibration_metrics"]
    assert metrics["physics.coverage_95"]["value"] == pytest.approx(
        final_rows.query("method == 'physics' and level == 0.95")["coverage"].iloc[0]
    )
    assert "physics.area_99" in metrics and "baseline.lambda_90" in metrics
    assert "| physics | 95 % | 48 |" in cv_run["calibration_summary_markdown"]
    assert cv_run["calibration_figure"].axes[0].get_yscale() == "log"
    table = cv_run["table_i_calibrated"]
    overall = table[table["scope"] == "all"].set_index("method")
    assert set(table["scope"]) == {"all", "Changchun", "Chongqing"}
    assert (overall["n"] == 386).all() and overall["coverage"].between(0.93, 0.97).all()
    assert overall.loc["physics", "mean_area"] == pytest.approx(
        final_rows.query("method == 'physics' and level == 0.95")["mean_area"].iloc[0]
    )


def test_calibration_of_fold_f_ignores_fold_f_through_the_node(cv_run):
    """Leakage: λ of fold f does not move when fold f's own gauges are multiplied by 10."""
    results = cv_run["reachable_sets"]
    scaled = results.copy()
    in_fold = scaled["fold"] == 3
    scaled.loc[in_fold, "gauge_per_step"] = scaled.loc[in_fold, "gauge_per_step"].map(
        lambda g: [10 * x for x in g]
    )
    params = {**CALIBRATION["calibration"], "resamples": 1}
    none = pd.DataFrame()
    cv = _params(cv_folds=10)
    before = calibrate_methods(results, none, params, _resources(cv))[0]
    after = calibrate_methods(scaled, none, params, _resources(cv))[0]
    key = ["method", "level", "step", "fold"]
    merged = before.merge(after, on=key, suffixes=("", "_scaled"))
    own = merged["fold"] == "3"
    assert np.array_equal(merged.loc[own, "lambda"], merged.loc[own, "lambda_scaled"])
    others = merged[~own & (merged["fold"] != "all")]
    assert (others["lambda_scaled"] >= others["lambda"]).all()
    assert (others["lambda_scaled"] > others["lambda"]).any()


@pytest.fixture(scope="module")
def split_run():
    return _run_stage(cv_folds=None)


def test_without_cv_calibration_is_split_conformal_on_the_validation_tracks(split_run):
    sets, split = split_run["calibration_sets"], split_run["track_split"]
    split_of = split.set_index("track_id")["split"]
    assert set(sets["split"]) == {"validation", "test"}
    assert (sets["track_id"].map(split_of) == sets["split"]).all()
    # no calibration or test pedestrian (every ~n part) in the train-only history of both sets
    settings = SelectionSettings.from_params(_params(intersections=["Changchun", "Chongqing"]))
    evaluated, plan = calibration_plan(split_run["reachability_instances"], split, settings)
    [(history, _)] = plan.values()
    assert set(split_of[sorted(history)]) == {"train"}
    assert not set(base_track_ids(history)) & set(base_track_ids(sets["track_id"]))
    assert set(evaluated["instance_id"]) == set(sets["instance_id"])
    # λ: the ⌈(n+1)q⌉-th smallest validation gauge at 4.8 s, fold "validation"
    lambdas = split_run["calibration"]
    assert set(lambdas["fold"]) == {"validation"}
    physics = sets[(sets["method"] == "physics") & (sets["split"] == "validation")]
    final = np.sort([g[-1] for g in physics["gauge_per_step"]])
    at = lambdas.query("method == 'physics' and step == 48").set_index("level")
    for q in (0.90, 0.95, 0.99):
        rank = int(np.ceil((len(final) + 1) * q - 1e-9))
        expected = final[rank - 1] if rank <= len(final) else np.inf
        assert at.loc[q, "lambda"] == expected
    # every output, pooled over the test instances
    n_test = sets.loc[sets["split"] == "test", "instance_id"].nunique()
    summary = split_run["calibration_summary"]
    assert len(summary) == 3 * 3 * 48 and (summary["n"] == n_test).all()
    assert "split conformal" in split_run["calibration_summary_markdown"]
    assert "physics.coverage_95" in split_run["calibration_metrics"]
    assert split_run["calibration_figure"].axes[0].get_yscale() == "log"
    table = split_run["table_i_calibrated"]
    overall = table[table["scope"] == "all"].set_index("method")
    assert (overall["n"] == n_test).all()
    # the uncalibrated evaluation stays as it was: test tracks, train + validation history
    assert set(split_run["reachable_sets"]["track_id"].map(split_of)) == {"test"}


@pytest.fixture(scope="module")
def intersection_run():
    return _run_stage(cv_folds=10, cv_by="intersection")


def test_cv_by_intersection_predicts_each_intersection_from_the_other(intersection_run):
    results, split = intersection_run["reachable_sets"], intersection_run["track_split"]
    assert len(results) == 386 * 3
    fold_of = {"Changchun": 0, "Chongqing": 1}
    assert (results["fold"] == results["intersection"].map(fold_of)).all()
    # no instance's history holds its own intersection (the plan the engine ran)
    settings = SelectionSettings.from_params(
        _params(intersections=["Changchun", "Chongqing"], cv_folds=10, cv_by="intersection")
    )
    _, plan = plan_folds(intersection_run["reachability_instances"], split, settings)
    where = split.set_index("track_id")["intersection"]
    for name, fold in fold_of.items():
        assert name not in set(where[sorted(plan[fold][0])])
    # baseline and labeling need own-intersection history: every row falls back, reported so
    chosen = results[results["method"].isin(["baseline", "labeling"])]
    assert (chosen["status"] == "fallback_physics:no_own_intersection_history").all()
    assert (results.loc[results["method"] == "physics", "status"] == "ok").all()


def test_cv_by_intersection_calibrates_each_intersection_on_the_other_only(intersection_run):
    results = intersection_run["reachable_sets"]
    lambdas = intersection_run["calibration"]
    assert set(lambdas["fold"]) == {"0", "1", "all"}
    # λ of Changchun (fold 0) = the ⌈(n+1)q⌉-th smallest of Chongqing's n gauges at 4.8 s
    other = results[(results["method"] == "physics") & (results["intersection"] == "Chongqing")]
    final = np.sort([g[-1] for g in other["gauge_per_step"]])
    at = lambdas.query("method == 'physics' and step == 48 and fold == '0'").set_index("level")
    for q in (0.90, 0.95):
        assert at.loc[q, "lambda"] == final[int(np.ceil((len(final) + 1) * q)) - 1]
    # leakage: multiplying Changchun's own gauges by 10 leaves Changchun's λ unchanged
    scaled = results.copy()
    own = scaled["intersection"] == "Changchun"
    scaled.loc[own, "gauge_per_step"] = scaled.loc[own, "gauge_per_step"].map(
        lambda g: [10 * x for x in g]
    )
    params = {**CALIBRATION["calibration"], "resamples": 1}
    loio = _params(cv_folds=10, cv_by="intersection")
    none = pd.DataFrame()
    before = calibrate_methods(results, none, params, _resources(loio))[0]
    after = calibrate_methods(scaled, none, params, _resources(loio))[0]
    merged = before.merge(after, on=["method", "level", "step", "fold"], suffixes=("", "_scaled"))
    changchun = merged[merged["fold"] == "0"]
    assert np.array_equal(changchun["lambda"], changchun["lambda_scaled"])
    chongqing = merged[merged["fold"] == "1"]
    assert (chongqing["lambda_scaled"] > chongqing["lambda"]).any()


@pytest.mark.integration  # fits six difficulty models on the SinD sample
def test_cv_by_intersection_adaptive_calibration_never_fits_on_the_calibrated_intersection(
    intersection_run,
):
    """The leak test above, extended to calibration.adaptive: Changchun's (fold 0) difficulty
    is fitted without its tracks (moving their futures changes none of its d_k(x)), and its
    adaptive λ does not move when Changchun's own gauges do."""
    results, resources = intersection_run["reachable_sets"], intersection_run["method_resources"]
    adaptive = {"enabled": True, "quantiles": [0.5], "exponents": [1.0], "max_iter": 20}
    params = {**CALIBRATION["calibration"], "resamples": 1, "adaptive": adaptive}
    context = pd.DataFrame(columns=list(CONTEXT_COLUMNS))  # no context known: motion only
    none = pd.DataFrame()
    models, difficulty = fit_calibration_difficulty(results, none, context, params, resources)
    split = intersection_run["track_split"]
    changchun = set(split["track_id"][split["intersection"] == "Changchun"])
    assert set(models) == {"0", "1", "all"} and not changchun & set(models["0"].tracks)
    instances = resources.instances.copy()
    own = instances["track_id"].isin(changchun).to_numpy()
    instances.loc[own, "truth_x"] = instances.loc[own, "truth_x"].map(lambda v: np.asarray(v) + 5)
    moved = replace(resources, instances=instances)
    _, moved_difficulty = fit_calibration_difficulty(results, none, context, params, moved)
    d, d_moved = (
        np.stack(t["difficulty_per_step"].to_numpy()) for t in (difficulty, moved_difficulty)
    )
    fold_zero = (difficulty["fold"] == "0").to_numpy()
    assert fold_zero.any() and np.array_equal(d[fold_zero], d_moved[fold_zero])
    assert not np.allclose(d[~fold_zero], d_moved[~fold_zero])  # Chongqing's saw Changchun's
    scaled = results.copy()
    scaled_rows = (scaled["intersection"] == "Changchun").to_numpy()
    scaled.loc[scaled_rows, "gauge_per_step"] = scaled.loc[scaled_rows, "gauge_per_step"].map(
        lambda g: [10 * x for x in g]
    )
    before = calibrate_methods(results, none, params, resources, difficulty)[0]
    after = calibrate_methods(scaled, none, params, resources, difficulty)[0]
    merged = before.merge(after, on=["method", "level", "step", "fold"], suffixes=("", "_scaled"))
    merged = merged[merged["method"] == "physics_adaptive"]
    changchun_lambda = merged[merged["fold"] == "0"]
    assert np.array_equal(changchun_lambda["lambda"], changchun_lambda["lambda_scaled"])
    chongqing = merged[merged["fold"] == "1"]
    assert (chongqing["lambda_scaled"] > chongqing["lambda"]).any()


def test_without_cv_and_without_validation_rows_the_summary_says_not_calibratable():
    rows = pd.DataFrame(
        {
            "instance_id": ["a"],
            "track_id": ["r/P1"],
            "fold": [0],
            "method": ["physics"],
            "gauge_per_step": [[0.5] * 48],
            "area_per_step": [[1.0] * 48],
        }
    )
    lambdas, summary, markdown, metrics, _ = calibrate_methods(
        rows, rows.assign(split="test"), {}, _resources(_params(cv_folds=None))
    )
    assert lambdas.empty and summary.empty and metrics == {}
    assert "not calibratable: no validation or no test instances" in markdown


def test_unknown_calibration_key_is_an_error():
    with pytest.raises(ValueError, match="unknown parameter calibration.level: did you mean"):
        calibrate_methods(pd.DataFrame(), pd.DataFrame(), {"level": 0.9}, _resources(_params()))


def test_regions_labels_and_summary(cv_run):
    assert sorted(cv_run["intersection_regions"]) == [
        "Changchun",
        "Chongqing",
        "Tianjin",
    ]  # no demo
    assert (cv_run["chunk_labels"]["label"] != "unavailable").all()
    summary = cv_run["reachability_summary"]
    assert summary["instances"] == 386 and summary["steps_of_times"] == {
        "1s": 10,
        "2.4s": 24,
        "4.8s": 48,
    }
    for method in ("baseline", "labeling", "physics"):
        row = summary["methods"][method]
        assert 0 < row["served_share"] <= 1 and 0 <= row["inclusion_4.8s"] <= 1
    metrics = cv_run["reachability_metrics"]
    assert metrics["physics.inclusion_4.8s"]["value"] == pytest.approx(383 / 386)
    assert "baseline.inclusion" not in metrics  # per step: in reachable_sets, not logged again
    assert "| Physics bound | 386 | 100.0 %" in cv_run["reachability_summary_markdown"]  # labels


def test_unknown_method_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown methods"):
        SelectionSettings.from_params(_params(methods=["baseline", "transformer"]))


def test_summary_node_on_a_hand_made_table():
    rows = pd.DataFrame(
        {
            "instance_id": ["a", "b", "a", "b"],
            "method": ["baseline", "baseline", "physics", "physics"],
            "status": ["ok", "fallback_history:no_data", "ok", "ok"],
            "final_area": [1.0, 3.0, 2.0, 2.0],
            "k_chunks": [5, 9, 0, 0],
            "time_s": 0.0,
            "inclusion_per_step": [[True] * 48, [False] * 48, [True] * 48, [True] * 47 + [False]],
        }
    )
    report, table, markdown, metrics = summarise_reachable_sets(
        rows, _resources(_params(methods=["baseline", "physics"]))
    )
    m = report["methods"]["baseline"]
    assert m["served_share"] == 0.5 and m["inclusion_4.8s"] == 0.5 and m["median_final_area"] == 2.0
    assert m["fallbacks"] == {"fallback_history:no_data": 1} and m["mean_k_chunks"] == 5
    assert report["methods"]["physics"]["inclusion_4.8s"] == 0.5 and list(table["method"]) == [
        "baseline",
        "physics",
    ]
    assert list(table["method_label"]) == ["Baseline", "Physics bound"]  # ids and labels
    assert "| Baseline | 2 | 50.0 %" in markdown
    assert metrics["physics.inclusion_4.8s"] == {"value": 0.5, "step": 0}
    assert metrics["baseline.mean_final_area"] == {"value": 2.0, "step": 0}


def test_only_the_demo_variant_reads_the_demo_regions():
    assert "demo_regions" not in create_pipeline().inputs()
    assert "demo_regions" in create_pipeline(demo_regions=True).inputs()
    demo = regions_geojson(Geometry())
    assert list(build_intersection_regions({}, ".", {}, demo)) == [demo["properties"]["name"]]
    assert build_intersection_regions({}, ".", {}) == {}
