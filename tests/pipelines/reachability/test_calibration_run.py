"""Real Kedro sessions on the small demo, with CV and without: every calibration output written
(in MLflow with CV)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import SMALL_DEMO
from mlflow.tracking import MlflowClient

from ped_pipeline.reachability.zonotope import GAUGE_INSIDE_TOL

pytestmark = pytest.mark.integration  # real kedro runs

NO_CV = (
    "train.max_epochs=1,train.model.d_model=16,train.model.n_heads=4,train.model.n_layers=1,"
    "train.model.d_ff=32,cluster.hdbscan.min_samples=5,reachability.n_jobs=1,"
    "calibration.resamples=20"
)
TINY = f"{NO_CV},reachability.cv_folds=3"
CALIBRATION_REPORTS = (
    "calibration_summary.csv",
    "calibration_summary.md",
    "calibration_coverage_area.png",
    "table_i_calibrated.csv",
    "table_i_calibrated.md",
)


def test_a_cv_run_writes_every_calibration_output(project_copy, run_kedro):
    run_kedro(project_copy, "run", "--pipelines=demo", f"--params={SMALL_DEMO},{TINY}")
    data = project_copy / "data"
    report = data / "08_reporting"
    for name in CALIBRATION_REPORTS:
        assert (report / name).stat().st_size > 0, name
    lambdas = pd.read_parquet(data / "07_model_output" / "calibration.parquet")
    assert set(lambdas["fold"]) == {"0", "1", "2", "all"}
    results = pd.read_parquet(data / "07_model_output" / "reachable_sets.parquet")
    assert set(lambdas["method"]) == set(results["method"])
    gauge = np.stack(results["gauge_per_step"].to_numpy())  # every method, fallbacks included
    assert np.array_equal(gauge <= 1 + GAUGE_INSIDE_TOL, np.stack(results["inclusion_per_step"]))
    summary = pd.read_csv(report / "calibration_summary.csv")
    assert len(summary) == results["method"].nunique() * 3 * 48
    assert "not guaranteed" in (report / "calibration_summary.md").read_text()
    client = MlflowClient()
    experiment = client.get_experiment_by_name("ped_pipeline_demo")
    run = client.search_runs([experiment.experiment_id], order_by=["start_time DESC"])[0]
    assert "calibration.physics.area_95" in run.data.metrics
    assert "calibration.transformer_clusters.coverage_99" in run.data.metrics
    assert {a.path for a in client.list_artifacts(run.info.run_id)} >= {
        "calibration_summary.md",
        "table_i_calibrated.md",
        "calibration_coverage_area.png",
    }


def test_a_run_without_cv_writes_every_calibration_output(project_copy, run_kedro):
    """Split conformal: λ from the validation tracks, sets of both from train-only history."""
    run_kedro(project_copy, "run", "--pipelines=demo", f"--params={SMALL_DEMO},{NO_CV}")
    data = project_copy / "data"
    report = data / "08_reporting"
    for name in CALIBRATION_REPORTS:
        assert (report / name).stat().st_size > 0, name
    lambdas = pd.read_parquet(data / "07_model_output" / "calibration.parquet")
    assert set(lambdas["fold"]) == {"validation"}
    # the evaluation uses the cluster stage's spaces; the calibration sets spaces fitted on train
    log = (project_copy / "info.log").read_text()  # conf/logging.yml
    assert "transformer_clusters, fold 0: cluster stage" in log
    assert "transformer_clusters, fold 0: fitted on the fold" in log
    sets = pd.read_parquet(data / "07_model_output" / "calibration_sets.parquet")
    assert set(sets["split"]) == {"validation", "test"}
    assert set(lambdas["method"]) == set(sets["method"])
    summary = pd.read_csv(report / "calibration_summary.csv")
    n_test = sets.loc[sets["split"] == "test", "instance_id"].nunique()
    assert len(summary) == sets["method"].nunique() * 3 * 48 and (summary["n"] == n_test).all()
    assert "split conformal" in (report / "calibration_summary.md").read_text()
    table = pd.read_csv(report / "table_i_calibrated.csv")
    assert (table.loc[table["scope"] == "all", "n"] == n_test).all()
