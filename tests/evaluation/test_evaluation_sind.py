"""Both cluster methods on the SinD sample (a tiny real encoder, real clusters): 10-fold CV by
track, the cluster-stage path without CV, and the Tianjin scenario run with its recomputed sets."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from ped_pipeline.clustering import chunk_history, fit_raw_space, fit_table_space
from ped_pipeline.evaluation.fold_encoder import EncoderTraining, FoldEncoder
from ped_pipeline.evaluation.scenarios import recompute_sets, scenario_settings, scenario_table
from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.clusters import cluster_resources
from ped_pipeline.selection.engine import plan_folds, run_methods
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.oracle import label_chunks
from ped_pipeline.selection.regions import intersection_regions
from ped_pipeline.selection.settings import SelectionSettings

ROOT = Path(__file__).resolve().parents[2]
CLUSTER = yaml.safe_load((ROOT / "conf/base/parameters_cluster.yml").read_text())["cluster"]
TRAIN = yaml.safe_load((ROOT / "conf/base/parameters_train.yml").read_text())["train"]
REASONS = {"beyond_threshold", "no_clusters", "no_data", "no_continuation", "no_vector"}
SCENARIOS = {
    "cross_illegal": "Tianjin/scenarios/cross_illegal/P18#4",
    "cross_now": "Tianjin/scenarios/cross_now/P24#3",
    "not_cross": "Tianjin/scenarios/not_cross/P33#26",
}


@pytest.fixture(scope="module")
def sind(sind_in_process, sind_root):
    chunks, split = sind_in_process.chunks, sind_in_process.track_split
    tiny = {
        **TRAIN,
        "max_epochs": 1,
        "num_threads": 2,
        "model": {**TRAIN["model"], "d_model": 16, "n_heads": 4, "n_layers": 1, "d_ff": 32},
    }
    history = set(split.loc[split["split"] != "test", "track_id"])
    table = FoldEncoder(EncoderTraining.from_tables(chunks, split, tiny))(history)
    embeddings = pd.DataFrame(table.matrix, columns=[f"e{i}" for i in range(16)])
    embeddings.insert(0, "chunk_id", table.ids.to_numpy())
    intersections = {
        "Changchun": {"regions": str(ROOT / "conf/sind/regions/Changchun.geojson")},
        "Chongqing": {"map": "Chongqing/NR_ll2.osm"},
        "Tianjin": {"map": "Tianjin/mapfile-Tianjin.osm"},
    }
    labels = label_chunks(chunks, intersection_regions(intersections, sind_root, ROOT))
    params = yaml.safe_load((ROOT / "conf/base/parameters_reachability.yml").read_text())
    params = params["reachability"]
    return {
        "chunks": chunks,
        "split": split,
        "instances": build_instances(sind_in_process.tracks, None),
        "embeddings": embeddings,
        "labels": labels,
        "options": ReachabilityOptions(**params["options"]),
        "params": params,
    }


def _settings(sind, **overrides) -> SelectionSettings:
    params = {
        **sind["params"],
        "methods": ["raw_clusters", "transformer_clusters", "physics"],
        "progress": False,
        "n_jobs": 2,
        **overrides,
    }
    return SelectionSettings.from_params(params)


def _served_or_fallback(results: pd.DataFrame) -> None:
    status = results["status"]
    fallback = status.str.extract(r"^fallback_(?:history|physics):(\w+)$")[0]
    assert (status.eq("ok") | fallback.isin(REASONS)).all(), status.value_counts()
    assert (results.loc[status.eq("ok"), "k_chunks"] > 0).all()
    assert results["area_per_step"].map(len).eq(48).all()


def test_cv_both_cluster_methods_serve_every_instance_or_record_a_fallback(sind):
    settings = _settings(sind, cv_folds=10, intersections=["Changchun", "Chongqing"])
    resources = cluster_resources(
        method_params={},
        cluster_params=CLUSTER,
        embeddings=sind["embeddings"],
        track_split=sind["split"],
        cv_folds=10,
    )
    results = run_methods(
        sind["instances"],
        sind["chunks"],
        sind["split"],
        sind["labels"],
        settings=settings,
        options=sind["options"],
        methods=methods(resources),
    )
    clusters = results[results["method"] != "physics"]
    assert len(clusters) == 386 * 2 and clusters["instance_id"].nunique() == 386
    _served_or_fallback(clusters)
    for method in ("raw_clusters", "transformer_clusters"):
        assert (clusters.loc[clusters["method"] == method, "status"] == "ok").mean() > 0.5
    log = pd.DataFrame(resources.fold_log)
    assert len(log) == 20 and (log["source"] == "fitted on the fold").all()
    assert resources.encoder_mode.startswith("one encoder")


def test_without_cv_the_cluster_stage_indexes_serve(sind):
    chunks, split = sind["chunks"], sind["split"]
    history = chunk_history(chunks, split)
    params = {**CLUSTER, "hdbscan": {**CLUSTER["hdbscan"], "min_samples": 10}}
    _, raw = fit_raw_space(chunks, history, params)  # the cluster stage's recipe
    emb = fit_table_space(sind["embeddings"], history, params, "emb")
    resources = cluster_resources(
        method_params={"n_clusters": 2},
        cluster_params=params,
        embeddings=sind["embeddings"],
        raw_standardiser=raw.standardiser.to_dict(),
        raw_index=raw.index,
        transformer_index=emb.index,
        track_split=split,
        cv_folds=None,
    )
    results = run_methods(
        sind["instances"],
        chunks,
        split,
        sind["labels"],
        settings=_settings(sind, intersections=["Changchun", "Chongqing"]),
        options=sind["options"],
        methods=methods(resources),
    )
    _served_or_fallback(results[results["method"] != "physics"])
    assert {r["source"] for r in resources.fold_log} == {"cluster stage"}
    assert (results.loc[results["method"] != "physics", "status"] == "ok").any()


def test_tianjin_scenarios_from_the_other_intersections(sind):
    chunks, split = sind["chunks"], sind["split"]
    assert set(SCENARIOS.values()) <= set(sind["instances"]["chunk_id"])
    base = _settings(sind, methods=["baseline", "labeling", "raw_clusters", "transformer_clusters"])
    settings, options = scenario_settings(base, sind["options"], ["Tianjin"], "relative")
    resources = cluster_resources(
        method_params={},
        cluster_params=CLUSTER,
        embeddings=sind["embeddings"],
        track_split=split,
        cv_folds=None,  # no stage index given: the spaces are fitted on the history
    )
    results = run_methods(
        sind["instances"],
        chunks,
        split,
        sind["labels"],
        settings=settings,
        options=options,
        methods=methods(resources),
    )
    sets = recompute_sets(
        SCENARIOS.values(),
        sind["instances"],
        chunks,
        split,
        sind["labels"],
        settings=settings,
        options=options,
        methods=methods(resources),
    )
    assert set(results["intersection"]) == {"Tianjin"} and results["track_id"].nunique() == 3
    labels = results.drop_duplicates("chunk_id").set_index("chunk_id")["label"]
    assert {labels[c] for c in SCENARIOS.values()} == set(SCENARIOS)  # the oracle agrees
    own = results[results["method"].isin(["baseline", "labeling"])]
    assert own["status"].str.startswith("fallback_physics:").all()  # no Tianjin history
    _served_or_fallback(results[results["method"].str.endswith("_clusters")])
    table = scenario_table(results, SCENARIOS, list(settings.methods))
    assert len(table) == 3 * 4
    paper = table.set_index(["scenario", "method"])["paper_area"]
    assert paper[("cross_illegal", "transformer_clusters")] == 73.8813
    assert math.isnan(paper[("cross_now", "raw_clusters")])
    final = results.set_index(["chunk_id", "method"])["final_area"]
    for chunk_id, item in sets.items():  # the drawn sets are the evaluated ones
        assert len(item.future) == 48 and item.past.shape == (50, 2)
        for method, pred in item.methods.items():
            assert pred.final_area == pytest.approx(final[(chunk_id, method)], rel=1e-9)
            assert len(pred.sets) == 49
    assert np.isfinite(table["final_area"]).all()


def test_cv_with_the_encoder_retrained_per_fold(sind):
    chunks, split = sind["chunks"], sind["split"]
    settings = _settings(
        sind,
        methods=["transformer_clusters"],
        cv_folds=3,
        intersections=["Changchun", "Chongqing"],
    )
    tiny = {
        **TRAIN,
        "max_epochs": 1,
        "num_threads": 1,
        "model": {**TRAIN["model"], "d_model": 8, "n_heads": 2, "n_layers": 1, "d_ff": 16},
    }
    _, plan = plan_folds(sind["instances"], split, settings)
    resources = cluster_resources(
        method_params={},
        cluster_params=CLUSTER,
        track_split=split,
        cv_folds=3,
        fold_history={fold: history for fold, (history, _) in plan.items()},
        fold_embeddings=FoldEncoder(EncoderTraining.from_tables(chunks, split, tiny)),
    )
    results = run_methods(
        sind["instances"],
        chunks,
        split,
        None,
        settings=settings,
        options=sind["options"],
        methods=methods(resources),
    )
    assert results["instance_id"].nunique() == 386
    _served_or_fallback(results)
    assert [r["source"] for r in resources.fold_log] == [
        "fitted on the fold, encoder retrained on the fold"
    ] * 3
    assert resources.encoder_mode == "retrained per fold on the fold's history"
