"""Stages run alone once their inputs exist, a missing input stops a run with one line, and
kedro viz draws the default pipeline with its stages and layers (real Kedro runs in project copies)."""

from __future__ import annotations

import json
import subprocess

import pytest
from conftest import TINY_TRAIN
from mlflow.tracking import MlflowClient

pytestmark = pytest.mark.integration  # real kedro runs in project copies

SIND_STAGES = (
    "data_processing",
    "train",
    "embed",
    "cluster",
    "reachability",
    "evaluation",
    "predictor",
)


def _last_line(result: subprocess.CompletedProcess) -> str:
    return (result.stdout + result.stderr).strip().splitlines()[-1]


@pytest.mark.parametrize("option", ["--pipeline=train", "--pipelines=train"])
def test_a_missing_input_stops_the_run_with_one_line_before_mlflow(
    option, project_copy, run_kedro, tmp_path, monkeypatch
):
    store = f"sqlite:///{tmp_path / 'own_store.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", store)
    result = run_kedro(project_copy, "run", option, check=False)
    assert result.returncode != 0
    assert _last_line(result) == (
        "Error: chunks (data/05_model_input/chunks.parquet) does not exist: "
        "run kedro run --pipelines=demo_data,data_processing first"
    )
    assert "Traceback" not in result.stdout + result.stderr
    client = MlflowClient(tracking_uri=store)
    experiments = [e.experiment_id for e in client.search_experiments()]
    assert client.search_runs(experiments) == []  # no run was opened, not even a FAILED one
    assert not any((project_copy / "data").rglob("*.*"))  # nothing written


def test_real_recordings_never_get_the_demo(project_copy, run_kedro, sind_root):
    sind = f"--params=raw_dir={sind_root}"
    demo = run_kedro(project_copy, "run", "--env=sind", "--pipelines=demo", sind, check=False)
    assert demo.returncode != 0
    assert _last_line(demo).startswith(f"Error: raw_dir={sind_root} is not the demo folder")
    # A missing raw folder is no cue for the demo: nothing writes it.
    typo = run_kedro(project_copy, "run", "--params=raw_dir=nowhere", check=False)
    line = _last_line(typo)
    assert line.startswith("Error: raw_recordings (nowhere): raw_dir '")
    assert "nowhere' does not exist or is not a folder; no pipeline writes it" in line
    assert not any((project_copy / "data").rglob("*.*"))


def test_sind_stages_run_one_by_one_without_the_demo(project_copy, run_kedro, sind_root):
    # a tiny encoder, 2 epochs: the test is that each stage runs from the files the one before wrote
    params = f"raw_dir={sind_root},{TINY_TRAIN},train.max_epochs=2,reachability.progress=false"
    for stage in SIND_STAGES:
        run_kedro(project_copy, "run", "--env=sind", f"--pipelines={stage}", f"--params={params}")
    data = project_copy / "data"
    assert (data / "sind/08_reporting/table_i.csv").is_file()
    assert (data / "sind/07_model_output/predictor/manifest.json").is_file()
    assert [p for p in data.rglob("*") if "demo" in p.name] == []


@pytest.mark.xdist_group("small_demo_run")  # its run (conftest.py) shared with other files
def test_kedro_viz_shows_stages_layers_and_every_dataset(small_demo_run, run_kedro):
    run_kedro(small_demo_run.project, "viz", "build", "--include-previews")
    api = small_demo_run.project / "build" / "api"
    for name in ("main", "pipelines/demo"):
        graph = json.loads((api / name).read_text())
        assert graph["layers"] == [
            "raw",
            "intermediate",
            "primary",
            "model_input",
            "models",
            "model_output",
            "reporting",
        ]
    main = json.loads((api / "main").read_text())
    assert set(main["modular_pipelines"]) == {"__root__", *SIND_STAGES}
    data_nodes = {n["name"]: n["id"] for n in main["nodes"] if n["type"] == "data"}
    panels = {name: json.loads((api / "nodes" / i).read_text()) for name, i in data_nodes.items()}
    assert panels["chunks"]["preview_type"] == "TablePreview"
    for name in ("reachable_sets", "reachability_instances"):  # array columns: no preview
        assert panels[name]["preview"] is None and panels[name]["stats"]["rows"] > 0
