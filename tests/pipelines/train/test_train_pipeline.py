"""train pipeline: nodes on hand-made frames, the pipeline on an in-memory catalog, and a real
``KedroSession`` on the SinD sample that leaves a complete MLflow run."""

from __future__ import annotations

import json
import shutil
from copy import deepcopy
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from kedro.io import DataCatalog, MemoryDataset
from kedro.runner import SequentialRunner
from kedro_datasets.json import JSONDataset
from matplotlib.figure import Figure
from mlflow.tracking import MlflowClient

from ped_pipeline.datasets.torch_model import TorchModelDataset
from ped_pipeline.encoder import TrajectoryEncoder
from ped_pipeline.pipelines.train import create_pipeline
from ped_pipeline.pipelines.train.nodes import plot_training_curve, split_chunks, train_model
from ped_pipeline.trajectories import DT, chunk_tracks

ROOT = Path(__file__).resolve().parents[3]
PARAMS = yaml.safe_load((ROOT / "conf" / "base" / "parameters_train.yml").read_text())["train"]
TINY = {
    "max_epochs": 2,
    "batch_size": 32,
    "num_threads": 1,
    "progress": False,
    "model": {"d_model": 16, "n_heads": 2, "n_layers": 1, "d_ff": 32},
}


def tiny_params(**overrides) -> dict:
    params = deepcopy(PARAMS)
    for key, value in {**TINY, **overrides}.items():
        params[key] = {**params[key], **value} if isinstance(value, dict) else value
    return params


def hand_made(n_tracks: int = 12, rows: int = 120) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Walks of ``rows`` samples (2 full chunks and a padded one each) and their split."""
    rng = np.random.default_rng(0)
    parts = []
    for i in range(n_tracks):
        t = np.arange(rows) * DT
        v = rng.uniform(0.5, 1.5, 2) * rng.choice([-1, 1], 2)
        parts.append(
            pd.DataFrame(
                {
                    "intersection": "A",
                    "recording": "A/r",
                    "track_id": f"A/r/P{i}",
                    "frame": np.arange(rows),
                    "t": t,
                    "x": v[0] * t,
                    "y": v[1] * t + 0.1 * np.sin(t),
                    "vx": v[0],
                    "vy": v[1] + 0.1 * np.cos(t),
                    "ax": 0.0,
                    "ay": -0.1 * np.sin(t),
                }
            )
        )
    chunks, _ = chunk_tracks(pd.concat(parts, ignore_index=True))
    split = ["train"] * 8 + ["validation"] * 3 + ["test"] * (n_tracks - 11)
    track_split = pd.DataFrame(
        {
            "intersection": "A",
            "recording": "A/r",
            "track_id": [f"A/r/P{i}" for i in range(n_tracks)],
            "split": split,
        }
    )
    return chunks, track_split


def test_split_chunks_keeps_train_and_validation_in_chunk_order():
    chunks, track_split = hand_made()
    train, validation = split_chunks(chunks, track_split, PARAMS["model"])
    assert len(train["chunk_id"]) == 8 * 3 and len(validation["chunk_id"]) == 3 * 3
    assert train["values"].shape == (24, 50, 6) and train["padding"][:, -1].sum() == 8
    assert all(c.startswith(("A/r/P8#", "A/r/P9#", "A/r/P10#")) for c in validation["chunk_id"])
    assert not any("A/r/P11#" in c for c in [*train["chunk_id"], *validation["chunk_id"]])


def test_split_chunks_errors_name_the_problem():
    chunks, track_split = hand_made()
    no_validation = track_split.assign(split=track_split["split"].replace("validation", "test"))
    with pytest.raises(ValueError, match="validation split holds no chunk"):
        split_chunks(chunks, no_validation, PARAMS["model"])
    with pytest.raises(
        ValueError, match="chunks have 50 steps, the encoder expects model.max_len=40"
    ):
        split_chunks(chunks, track_split, {**PARAMS["model"], "max_len": 40})
    with pytest.raises(ValueError, match=r"lacks column\(s\) \['ax'\]"):
        split_chunks(chunks.drop(columns="ax"), track_split, PARAMS["model"])


def test_train_node_gives_fixed_masks_the_schedule_and_the_normalisation():
    chunks, track_split = hand_made()
    train, validation = split_chunks(chunks, track_split, PARAMS["model"])
    tiny = {
        **PARAMS,
        "max_epochs": 1,
        "num_threads": 1,
        "progress": False,
        "model": {**PARAMS["model"], "d_model": 8, "n_heads": 2, "n_layers": 1, "d_ff": 16},
    }
    masks, schedule, normalisation, *_ = train_model(train, validation, tiny)
    again, *_ = train_model(train, validation, tiny)
    assert masks.shape == (1, 9, 50, 6) and np.array_equal(masks, again)
    assert not masks[0][validation["padding"]].any()
    assert len(schedule) == 1 and schedule[0]["ratio"] == pytest.approx(PARAMS["masking"]["ratio"])
    real = train["values"][~train["padding"]]
    np.testing.assert_allclose(normalisation["mean"], real.mean(axis=0), rtol=1e-12)


def run_in_memory(
    chunks: pd.DataFrame, track_split: pd.DataFrame, params: dict, files: Path
) -> DataCatalog:
    """The pipeline on an in-memory catalog; the outputs that later nodes consume (and the runner
    then releases) go to files."""
    pipeline = create_pipeline()
    inputs = {
        "chunks": chunks,
        "track_split": track_split,
        "params:train": params,
        **{f"params:train.{k}": v for k, v in params.items()},
    }
    catalog = DataCatalog({name: MemoryDataset(value) for name, value in inputs.items()})
    for name in pipeline.all_outputs():
        catalog[name] = MemoryDataset(copy_mode="assign")
    catalog["encoder_model"] = TorchModelDataset(filepath=str(files / "encoder_model.pt"))
    for name in ("encoder_normalisation", "training_history"):
        catalog[name] = JSONDataset(filepath=str(files / f"{name}.json"))
    SequentialRunner().run(pipeline, catalog)
    return catalog


def test_pipeline_on_an_in_memory_catalog(tmp_path):
    chunks, track_split = hand_made()
    catalog = run_in_memory(chunks, track_split, tiny_params(), tmp_path)
    model = catalog.load("encoder_model")
    assert isinstance(model, TrajectoryEncoder) and model.config.d_model == 16
    metrics = catalog.load("training_metrics")
    assert [m["step"] for m in metrics["train_loss"]] == [0, 1]
    assert len(metrics["validation_loss"]) == 2
    report = catalog.load("learning_check_report")
    assert {"model_mse", "interpolation_mse", "chunk_mean_mse", "model_beats_interpolation"} <= set(
        report
    )
    assert report["interpolation_mse"] < report["chunk_mean_mse"]
    assert set(catalog.load("learning_check_metrics")) >= {
        "model_mse",
        "interpolation_mse",
        "chunk_mean_mse",
    }
    assert isinstance(catalog.load("training_curve"), Figure)
    normalisation = catalog.load("encoder_normalisation")
    assert normalisation["method"] == "standard" and len(normalisation["mean"]) == 6
    history = catalog.load("training_history")
    assert history["n_parameters"] == model.n_parameters() and history["train_chunks"] == 24


def test_training_curve_marks_best_epoch_and_hardening():
    epochs = [
        {"epoch": e, "stage": e // 2, "train_loss": 1 / (e + 1), "validation_loss": 1.2 / (e + 1)}
        for e in range(5)
    ]
    figure = plot_training_curve({"epochs": epochs, "best_epoch": 4, "loss": "all"})
    labels = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
    assert labels == ["train", "validation", "best (epoch 4)", "masking hardened"]  # as stored


@pytest.mark.integration
def test_kedro_run_on_sind_logs_params_losses_model_and_curve(
    sind_processed, tmp_path, monkeypatch, run_kedro
):
    """``kedro run --pipelines=train`` then ``--pipelines=embed`` in a copy of the SinD project,
    each a real KedroSession in its own process, logging to a fresh MLflow store."""
    store = tmp_path / "mlflow"
    store.mkdir()
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{store / 'mlflow.db'}")
    project = tmp_path / "project"
    shutil.copytree(sind_processed.project_path, project)
    data = project / "data" / "sind"
    tiny = (
        "train.max_epochs=2,train.num_threads=1,train.progress=false,train.model.d_model=32,"
        "train.model.n_heads=4,train.model.n_layers=1,train.model.d_ff=64,embed.num_threads=1"
    )

    run_kedro(project, "run", "--env=sind", "--pipelines=train", f"--params={tiny}")
    run_kedro(project, "run", "--env=sind", "--pipelines=embed", "--params=embed.num_threads=1")

    history = json.loads((data / "08_reporting" / "training_history.json").read_text())
    assert len(history["epochs"]) == 2 and history["model"]["d_model"] == 32
    check = json.loads((data / "08_reporting" / "learning_check.json").read_text())
    assert check["chunks"] == history["validation_chunks"]
    assert (data / "08_reporting" / "training_curve.png").stat().st_size > 5_000
    embeddings = pd.read_parquet(data / "07_model_output" / "embeddings.parquet")
    assert list(embeddings.columns) == ["chunk_id", *[f"e{i}" for i in range(32)]]
    assert embeddings["chunk_id"].tolist() == sind_processed.chunks["chunk_id"].unique().tolist()
    assert (embeddings.dtypes.iloc[1:] == np.float32).all() and np.isfinite(
        embeddings.iloc[:, 1:]
    ).all().all()

    client = MlflowClient()
    experiment = client.get_experiment_by_name("ped_pipeline_sind")
    [run] = [  # the run names say what ran: "sind · train · <overrides>"
        r
        for r in client.search_runs([experiment.experiment_id])
        if r.data.tags.get("ped_pipeline.pipelines") == "train"
    ]
    assert run.info.status == "FINISHED"
    assert run.data.params["train.model.d_model"] == "32"
    assert run.data.params["train.masking.ratio"] == "0.1"
    configured = yaml.safe_load((project / "conf/base/parameters_train.yml").read_text())["train"]
    assert float(run.data.params["train.learning_rate"]) == configured["learning_rate"]
    assert run.data.params["train.lr_schedule"] == configured["lr_schedule"]
    for name in ("encoder.train_loss", "encoder.validation_loss"):
        steps = [(m.step, m.value) for m in client.get_metric_history(run.info.run_id, name)]
        assert [s for s, _ in steps] == [0, 1]
        assert [v for _, v in steps] == [h[name.split(".")[1]] for h in history["epochs"]]
    assert run.data.metrics["learning_check.interpolation_mse"] == pytest.approx(
        check["interpolation_mse"]
    )
    assert run.data.metrics["learning_check.model_mse"] == pytest.approx(check["model_mse"])
    artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {
        "training_curve.png",
        "learning_check.json",
        "training_history.json",
        "model",
    } <= artifacts
    model_files = {a.path for a in client.list_artifacts(run.info.run_id, "model")}
    assert model_files == {"model/encoder_model.pt", "model/encoder_normalisation.json"}


@pytest.mark.integration
@pytest.mark.xdist_group("default_demo")  # the longest test: its own unit, started first
def test_default_demo_run_beats_linear_interpolation(project_copy, run_kedro):
    """The default run's encoder stages on the default demo, with every default: on the validation
    chunks' hidden values the model beats linear interpolation, which beats the chunk mean."""
    run_kedro(
        project_copy,
        "run",
        "--pipelines=demo_data,data_processing,train",
        "--params=train.progress=false",
    )
    check = json.loads((project_copy / "data/08_reporting/learning_check.json").read_text())
    assert check["hidden_values"] > 5_000, check
    assert check["model_mse"] < check["interpolation_mse"] < check["chunk_mean_mse"], check
    assert check["model_beats_interpolation"]
