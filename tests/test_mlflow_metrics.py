"""One metric per fact: a real small demo run logs each number under one MLflow key (docs/runs.md,
"One metric per fact"), and the method ids (not display labels) name the keys."""

from __future__ import annotations

import json
from collections import defaultdict
from fractions import Fraction

import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from ped_pipeline.selection.settings import METHOD_LABELS

# a real kedro run: small_demo_run (conftest.py), shared by the tests of its group
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("small_demo_run")]

METHOD_IDS = {"baseline", "labeling", "raw_clusters", "transformer_clusters", "physics"}


def _is_count_or_share(value: float) -> bool:
    """A count or a ratio of counts (e.g. 16/20 instances inside): such values can coincide
    between different facts; a measured quantity (an area, a loss, a threshold) cannot."""
    return abs(float(Fraction(value).limit_denominator(10_000)) - value) < 1e-12


def _without_method(key: str) -> str:
    """The key with its method id left out: ``calibration.raw_clusters.area_90`` → ``calibration.area_90``."""
    return ".".join(part for part in key.split(".") if part not in METHOD_IDS)


def test_a_demo_run_logs_each_fact_once(small_demo_run):
    project_copy = small_demo_run.project
    client = MlflowClient(small_demo_run.uri)
    experiments = [e.experiment_id for e in client.search_experiments()]
    (run,) = client.search_runs(experiments)
    metrics = run.data.metrics
    assert {"reachability_metrics", "evaluation_metrics"} <= {k.split(".")[0] for k in metrics}

    # the same fact (the key without its dataset's prefix) under no two metrics datasets
    datasets_of_fact = defaultdict(set)
    for key in metrics:
        dataset, fact = key.split(".", 1)
        datasets_of_fact[fact].add(dataset)
    assert {f: d for f, d in datasets_of_fact.items() if len(d) > 1} == {}

    # no measured value under two keys (scalars; a history's per-epoch values are its own)
    scalars = {
        k: v for k, v in metrics.items() if len(client.get_metric_history(run.info.run_id, k)) == 1
    }
    summary = json.loads((project_copy / "data/08_reporting/evaluation_summary.json").read_text())[
        "methods"
    ]
    # a method's conditioned mean is its mean where no instance is left out (the paper's rule)
    same_by_rule = {
        frozenset(
            {
                f"reachability_metrics.{m}.mean_final_area",
                f"evaluation_metrics.{m}.conditioned_mean_final_area",
            }
        )
        for m, row in summary.items()
        if row["conditioned_instances"] == row["instances"]
    }
    keys_of_value = defaultdict(set)
    for key, value in scalars.items():
        if not _is_count_or_share(value):
            keys_of_value[value].add(key)
    repeated = [keys for keys in keys_of_value.values() if len(keys) > 1]
    # one measure of different methods is different facts: two methods that took the same
    # fallback on every instance (on this small run both cluster methods find no cluster in the
    # train-only space of the calibration) have equal sets, hence equal areas and λ
    same_measure = [keys for keys in repeated if len({_without_method(k) for k in keys}) == 1]
    assert [
        keys
        for keys in repeated
        if frozenset(keys) not in same_by_rule and keys not in same_measure
    ] == []

    # method ids in the keys and the data, display labels only beside them
    per_method = ("reachability_metrics", "evaluation_metrics")
    methods_in_keys = {k.split(".")[1] for k in metrics if k.split(".")[0] in per_method}
    assert methods_in_keys == set(summary) == METHOD_IDS
    reporting = project_copy / "data/08_reporting"
    table = pd.read_csv(reporting / "reachability_summary.csv")
    assert set(table["method"]) == METHOD_IDS
    assert set(table["method_label"]) == {METHOD_LABELS[m] for m in METHOD_IDS}
    results = pd.read_parquet(project_copy / "data/07_model_output/reachable_sets.parquet")
    assert set(results["method"]) == METHOD_IDS
    assert "Non-encoded" in (reporting / "table_i.md").read_text()

    # nothing empty produced or logged: the demo has no Tianjin scenario tracks
    artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert "table_i.md" in artifacts and not [a for a in artifacts if "tianjin" in a]
    assert not list(reporting.glob("tianjin_scenarios*"))
