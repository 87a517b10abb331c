"""evaluation pipeline: its nodes on hand-made frames, and `kedro run --env=paper` end to end on a
small configuration (small demo, tiny encoder, one epoch) with its files and MLflow run."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import SMALL_DEMO
from matplotlib.figure import Figure
from mlflow.tracking import MlflowClient

from ped_pipeline.datasets.summaries import SummariesDataset
from ped_pipeline.errors import UserError
from ped_pipeline.evaluation.settings import EvaluationSettings
from ped_pipeline.pipelines import tianjin_scenarios
from ped_pipeline.pipelines.evaluation import create_pipeline
from ped_pipeline.pipelines.evaluation.nodes import (
    make_table_i,
    plot_inclusion_vs_area,
    summarise_evaluation,
)
from ped_pipeline.pipelines.method_resources.nodes import assemble_method_resources
from ped_pipeline.pipelines.tianjin_scenarios.nodes import run_tianjin_scenarios
from ped_pipeline.trajectories import DT

ROOT = Path(__file__).resolve().parents[3]
REACH = yaml.safe_load((ROOT / "conf/base/parameters_reachability.yml").read_text())["reachability"]
EVAL = yaml.safe_load((ROOT / "conf/base/parameters_evaluation.yml").read_text())["evaluation"]
METHODS = ["baseline", "raw_clusters", "physics"]
TINY = (
    "train.max_epochs=1,train.model.d_model=16,train.model.n_heads=4,train.model.n_layers=1,"
    "train.model.d_ff=32,cluster.hdbscan.min_samples=5,reachability.n_jobs=1"
)


def _results() -> pd.DataFrame:
    rows = []
    for i, (label, track) in enumerate(
        [("cross_now", "A/r/P1"), ("cross_now", "A/r/P2"), ("not_cross", "A/r/P3")]
    ):
        for m, area in zip(METHODS, (10.0 * (i + 1), 5.0 * (i + 1), 167.0), strict=True):
            rows.append(
                {
                    "instance_id": f"{track}#0",
                    "chunk_id": f"{track}#0",
                    "track_id": track,
                    "intersection": "A",
                    "method": m,
                    "label": label,
                    "status": "ok",
                    "final_area": area,
                    "included_final": i != 1,
                    "k_chunks": 3,
                    "time_s": 0.0,
                    "inclusion_per_step": [True] * 47 + [i != 1],
                }
            )
    return pd.DataFrame(rows)


def _instances(results: pd.DataFrame) -> pd.DataFrame:
    ids = results["instance_id"].unique()
    return pd.DataFrame(
        {
            "instance_id": ids,
            "p0_x": 0.0,
            "p0_y": 0.0,
            "v0_x": 1.0,
            "v0_y": 0.0,
            "truth_x": [[0.1 * k for k in range(1, 49)]] * len(ids),
            "truth_y": [[0.0] * 48] * len(ids),
        }
    )


def _resources(reachability: dict, *, instances=None, track_split=None, chunk_labels=None):
    """The ``method_resources`` node's object for ``reachability`` and EVAL (no cluster stage)."""
    empty = pd.DataFrame()
    return assemble_method_resources(
        empty if instances is None else instances,
        empty,
        empty if track_split is None else track_split,
        chunk_labels,
        *(None,) * 4,
        reachability,
        {},
        {},
        EVAL,
        DT,
    )


def test_table_i_and_summary_nodes():
    results = _results()
    params = {**REACH, "methods": METHODS}
    table, markdown = make_table_i(results, _resources(params))
    picked = table[table["kind"] == "scenario"].set_index("row")["chunk_id"]
    assert picked["cross_now"] == "A/r/P1#0"  # median of 10, 20 is 15: a tie, smaller id
    assert "| A | not_cross | A/r/P3#0 (median of 1) |" in markdown
    split = pd.DataFrame(
        {"track_id": ["A/r/P1", "A/r/P2", "A/r/P3"], "split": ["train", "validation", "test"]}
    )
    summary, metrics = summarise_evaluation(
        results, _resources({**params, "cv_folds": 3}, track_split=split)
    )
    assert summary["instances"] == 3 and summary["cv_folds"] == 3
    assert summary["encoder"]["instances_whose_track_trained_the_encoder"] == 1
    assert summary["methods"]["raw_clusters"]["conditioned_instances"] == 2
    assert summary["methods"]["baseline"]["mean_final_area"] == pytest.approx(20.0)
    # the evaluation logs only what reachability_metrics does not hold (one metric per fact)
    assert metrics and {key.split(".", 1)[1] for key in metrics} == {"conditioned_mean_final_area"}
    json.dumps(summary)  # JSON-ready


def test_inclusion_vs_area_adds_only_runs_of_the_same_instances(tmp_path: Path):
    results = _results()
    params = {**REACH, "methods": METHODS}
    split = pd.DataFrame({"track_id": ["A/r/P1", "A/r/P2", "A/r/P3"], "split": "test"})
    resources = _resources(params, instances=_instances(results), track_split=split)
    summary, _ = summarise_evaluation(results, resources)
    same = {**summary, "setting": "paper"}
    other = {**summary, "setting": "other", "instances": 99}
    (tmp_path / "same.json").write_text(json.dumps(same))
    (tmp_path / "other.json").write_text(json.dumps(other))
    compared = SummariesDataset(
        [str(tmp_path / n) for n in ("same.json", "other.json", "none.json")]
    ).load()
    assert [c["setting"] for c in compared] == ["paper", "other"]  # none.json: not run yet
    figure = plot_inclusion_vs_area(summary, compared, results, resources)
    assert isinstance(figure, Figure)
    labels = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
    assert "defaults" in labels and "paper" in labels and "other" not in labels


def test_unknown_evaluation_keys_are_errors_naming_them():
    with pytest.raises(ValueError, match="unknown parameter evaluation.figures.compare"):
        EvaluationSettings.from_params({**EVAL, "figures": {"compare": []}})
    with pytest.raises(
        ValueError, match="unknown parameter evaluation.tabel_i: did you mean evaluation.table_i"
    ):
        EvaluationSettings.from_params({**EVAL, "tabel_i": {}})
    settings = EvaluationSettings.from_params(EVAL)
    assert settings.figures.times == (1.0, 2.0, 3.0, 4.8) and not settings.retrain_encoder


def test_pipeline_outputs():
    outputs = create_pipeline().all_outputs()
    assert {
        "table_i",
        "table_i_markdown",
        "evaluation_summary",
        "inclusion_horizon_figure",
        "inclusion_area_figure",
        "table_i_scenarios_figure",
    } <= outputs
    scenarios = {"scenario_reachable_sets", "tianjin_scenarios", "tianjin_scenarios_figure"}
    assert not scenarios & outputs  # their own pipeline, run only where the tracks exist
    assert scenarios <= tianjin_scenarios.create_pipeline().all_outputs()


def test_scenarios_without_their_tracks_stop_with_one_line():
    """Data without the paper's scenario tracks (the demo) gives no scenario output."""
    split = pd.DataFrame({"track_id": ["A/r/P1"], "split": ["test"]})
    instances = pd.DataFrame({"instance_id": ["A/r/P1#0"], "intersection": ["A"]})
    with pytest.raises(UserError, match="needs the paper's scenario tracks") as error:
        run_tianjin_scenarios({}, _resources(REACH, instances=instances, track_split=split))
    assert "\n" not in str(error.value)


@pytest.mark.integration
def test_paper_environment_end_to_end_on_a_small_demo(project_copy, run_kedro):
    run_kedro(
        project_copy,
        "run",
        "--env=paper",
        "--pipelines=demo",
        f"--params={SMALL_DEMO},{TINY}",
    )
    data = project_copy / "data" / "paper"
    report = data / "08_reporting"
    for name in (
        "table_i.md",
        "table_i.csv",
        "inclusion_vs_horizon.png",
        "inclusion_vs_area.png",
        "table_i_scenarios.png",
    ):
        assert (report / name).stat().st_size > 0, name
    assert not list(report.glob("tianjin_scenarios*"))  # the demo has no scenario tracks
    assert not (data / "07_model_output" / "scenario_reachable_sets.parquet").exists()
    results = pd.read_parquet(data / "07_model_output" / "reachable_sets.parquet")
    assert set(results["method"]) == {
        "baseline",
        "labeling",
        "raw_clusters",
        "transformer_clusters",
        "physics",
    }
    counts = results.groupby("method")["instance_id"].nunique()
    assert counts.nunique() == 1 and counts.iloc[0] > 0  # every instance by every method
    summary = json.loads((report / "evaluation_summary.json").read_text())
    assert summary["setting"] == "paper settings" and summary["history"] == "matched"
    assert summary["options"] == {
        "noise": "paper",
        "input_set": "signed_max",
        "input_definition": "measured",
        "frame": "absolute",
    }
    model = json.loads((data / "08_reporting" / "training_history.json").read_text())["model"]
    assert model["mask_channel"] is False
    index = json.loads((data / "06_models" / "raw_cluster_index.json").read_text())
    assert index["threshold"] == 3.0
    client = MlflowClient()
    experiment = client.get_experiment_by_name("ped_pipeline_paper")
    run = client.search_runs([experiment.experiment_id], order_by=["start_time DESC"])[0]
    assert "evaluation_metrics.transformer_clusters.conditioned_mean_final_area" in run.data.metrics
    assert "reachability_metrics.transformer_clusters.inclusion_4.8s" in run.data.metrics
    assert {a.path for a in client.list_artifacts(run.info.run_id)} >= {
        "table_i.md",
        "inclusion_vs_horizon.png",
    }
