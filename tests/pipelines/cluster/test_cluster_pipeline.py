"""cluster pipeline (with demo_scoring, the demo's ground-truth scores): nodes on small frames,
the whole pipeline in memory, and a real Kedro run."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from kedro.io import DataCatalog, MemoryDataset
from kedro.runner import SequentialRunner
from matplotlib.figure import Figure
from mlflow.tracking import MlflowClient

from ped_pipeline.clustering import NO_GROUND_TRUTH, NOT_FITTED, masked_time_mean
from ped_pipeline.datasets.annoy_index import AnnoyIndexDataset
from ped_pipeline.pipelines import demo_scoring
from ped_pipeline.pipelines.cluster import create_pipeline
from ped_pipeline.pipelines.cluster.nodes import make_cluster_labels, summarise_clusters
from ped_pipeline.trajectories import DT, chunk_tensor, chunk_tracks

PROJECT = Path(__file__).resolve().parents[3]
PARAMS = yaml.safe_load((PROJECT / "conf/base/parameters_cluster.yml").read_text())["cluster"]
SCORING = yaml.safe_load((PROJECT / "conf/base/parameters_demo_scoring.yml").read_text())
# Behaviour → (start x, start y, vx, vy): four modes the clusters should find.
BEHAVIOURS = {
    "walk_east": (-20, 0, 1.3, 0),
    "walk_north": (5, -20, 0, 1.3),
    "stand": (10, 10, 0, 0),
    "walk_west": (20, 30, -1.3, 0),
}


def _demo(n_tracks: int = 16, seed: int = 0) -> dict[str, pd.DataFrame]:
    """Small demo-like data: tracks of four behaviours, chunked by the real chunker."""
    rng = np.random.default_rng(seed)
    rows = []
    for b, (name, (x0, y0, vx, vy)) in enumerate(BEHAVIOURS.items()):
        for i in range(n_tracks):
            n = int(rng.integers(60, 100))  # one full chunk and a padded one
            t = np.arange(n) * DT
            speed = 1 + 0.1 * rng.normal()
            rows.append(
                pd.DataFrame(
                    {
                        "intersection": "Demo",
                        "recording": "Demo/rec",
                        "track_id": f"Demo/rec/{name}{i}",
                        "frame": np.arange(n),
                        "t": t,
                        "x": x0 + rng.normal(0, 1.0) + vx * speed * t,
                        "y": y0 + rng.normal(0, 1.0) + vy * speed * t,
                        "vx": np.full(n, vx * speed) + rng.normal(0, 0.05, n) + 0.01 * (b + 1),
                        "vy": np.full(n, vy * speed) + rng.normal(0, 0.05, n),
                        "ax": rng.normal(0, 0.05, n),
                        "ay": rng.normal(0, 0.05, n),
                    }
                )
            )
    chunks, _ = chunk_tracks(pd.concat(rows, ignore_index=True))
    tracks = chunks.drop_duplicates("track_id")[["intersection", "recording", "track_id"]]
    order = rng.permutation(len(tracks))
    split = np.where(order % 10 < 7, "train", np.where(order % 10 < 9, "validation", "test"))
    track_split = tracks.assign(split=split).reset_index(drop=True)
    ids = chunks["chunk_id"].drop_duplicates().to_numpy()
    phase = np.array([next(b for b in BEHAVIOURS if f"/{b}" in c) for c in ids], dtype=object)
    centres = {b: rng.normal(0, 4, 16) for b in BEHAVIOURS}
    embedding = np.stack([centres[p] for p in phase]) + rng.normal(0, 0.5, (len(ids), 16))
    embeddings = pd.DataFrame(embedding, columns=[f"e{i}" for i in range(16)]).assign(chunk_id=ids)
    truth = pd.DataFrame(
        {
            "chunk_id": ids,
            "phase": phase,
            "oracle_label": np.where(phase == "stand", "not_cross", "cross_straight"),
        }
    )
    return {
        "chunks": chunks,
        "track_split": track_split,
        "embeddings": embeddings[["chunk_id", *embeddings.columns[:-1]]],
        "demo_ground_truth_chunks": truth,
    }


def _params(**hdbscan) -> dict:
    params = {
        **PARAMS,
        "hdbscan": {**PARAMS["hdbscan"], "min_samples": 5, **hdbscan},
        "annoy": {**PARAMS["annoy"], "n_trees": 4},
    }
    return {
        "params:cluster": params,
        **{f"params:cluster.{k}": v for k, v in params.items()},
        "params:demo_scoring": SCORING["demo_scoring"],
    }


def _run(data: dict, params: dict, index_dir: Path | None = None) -> DataCatalog:
    """Run the pipeline and demo_scoring on an in-memory catalog; the indexes go to files when
    ``index_dir``."""
    pipeline, scoring = create_pipeline(), demo_scoring.create_pipeline()
    catalog = DataCatalog(
        {name: MemoryDataset(value) for name, value in {**data, **params}.items()}
    )
    for name in (pipeline + scoring).all_outputs():  # indexes, figures: passed on, never copied
        catalog[name] = MemoryDataset(copy_mode="assign")
    for space in ("raw", "transformer") if index_dir else ():
        catalog[f"{space}_cluster_index"] = AnnoyIndexDataset(str(index_dir / f"{space}.ann"))
    SequentialRunner().run(pipeline, catalog)  # intermediate memory datasets are released
    SequentialRunner().run(scoring, catalog)  # apart: cluster_labels stays in the catalog
    return catalog


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory) -> tuple[dict, DataCatalog]:
    data = _demo()
    return data, _run(data, _params(), tmp_path_factory.mktemp("cluster_indexes"))


def test_every_history_chunk_is_labelled_once_and_test_chunks_never_fitted(demo_run):
    data, catalog = demo_run
    labels = catalog.load("cluster_labels")
    history = (
        data["track_split"]
        .set_index("track_id")["split"]
        .reindex(labels["chunk_id"].str.rsplit("#", n=1).str[0])
        .to_numpy()
    )
    assert labels["chunk_id"].is_unique
    assert set(labels["chunk_id"]) == set(data["chunks"]["chunk_id"])
    in_history = np.isin(history, ["train", "validation"])
    assert (labels["in_history"].to_numpy() == in_history).all()
    for space in ("raw", "transformer"):
        assert (labels.loc[in_history, f"{space}_cluster"] >= -1).all()
        assert (labels.loc[~in_history, f"{space}_cluster"] == NOT_FITTED).all()
        assert (labels.loc[in_history, f"{space}_assigned"] == NOT_FITTED).all()
        assert (labels.loc[~in_history, f"{space}_assigned"] >= -1).all()
        assert labels.loc[~in_history, f"{space}_distance"].notna().all()
        assert labels.loc[in_history, f"{space}_distance"].isna().all()


def test_report_metrics_indexes_and_figures(demo_run):
    _, catalog = demo_run
    report = catalog.load("cluster_report")
    scores = catalog.load("demo_cluster_scores")
    for space in ("raw", "transformer"):
        part = report[space]
        assert part["clusters"]["n_clusters"] >= 2
        assert part["index"]["agreement"] >= 0.99
        assert part["index"]["threshold_info"]["rule"] == "loo_percentile"
        assert "ground_truth" not in part  # scored by demo_scoring, where ground truth exists
        truth = scores[space]["phase"]
        assert truth["ari"] > truth["ari_random_mean"] + 0.3
        assert truth["purity"] > truth["purity_random_mean"]
        assert isinstance(catalog.load(f"{space}_pca_figure"), Figure)
        index = catalog.load(f"{space}_cluster_index")
        assert index.threshold == part["index"]["threshold"] > 0
        assert set(index.clusters) == {int(c) for c in part["clusters"]["cluster_sizes"]}
    assert scores["transformer"]["phase"]["ari"] > 0.9  # well separated blobs
    metrics = catalog.load("cluster_metrics")
    assert metrics["raw.n_clusters"]["step"] == 0
    assert "transformer.annoy_exact_agreement" in metrics
    truth_metrics = catalog.load("demo_cluster_metrics")
    assert {"raw.phase_ari", "raw.phase_ari_random_mean"} <= set(truth_metrics)
    assert truth_metrics["raw.phase_ari"]["value"] == scores["raw"]["phase"]["ari"]
    scaler = catalog.load("raw_feature_standardiser")
    assert scaler["columns"] == ["x", "y", "vx", "vy", "ax", "ay"]


def test_without_ground_truth_the_report_says_so():
    data = _demo(n_tracks=10, seed=1)
    data["demo_ground_truth_chunks"] = data["demo_ground_truth_chunks"].assign(
        chunk_id=lambda d: "Other/" + d["chunk_id"]
    )  # the demo's chunks, not these
    catalog = _run(data, _params())
    scores = catalog.load("demo_cluster_scores")
    assert scores["raw"] == {"available": False, "note": NO_GROUND_TRUTH}
    assert catalog.load("demo_cluster_metrics") == {}


def test_missing_embeddings_are_a_clear_error():
    data = _demo(n_tracks=10, seed=2)
    data["embeddings"] = data["embeddings"].iloc[5:]
    with pytest.raises(ValueError, match="chunks have no vector"):
        _run(data, _params())


def test_cluster_labels_and_metrics_from_hand_made_frames():
    history = pd.DataFrame(
        {
            "chunk_id": ["a#0", "a#1", "t#0"],
            "track_id": ["a", "a", "t"],
            "split": ["train", "train", "test"],
            "in_history": [True, True, False],
        }
    )
    fitted = pd.DataFrame({"chunk_id": ["a#0", "a#1"], "cluster": [0, -1]})
    test = pd.DataFrame({"chunk_id": ["t#0"], "assigned": [-1], "distance": [4.0]})
    labels = make_cluster_labels(history, fitted, fitted, test, test)
    assert labels["raw_cluster"].tolist() == [0, -1, NOT_FITTED]
    assert labels["transformer_assigned"].tolist() == [NOT_FITTED, NOT_FITTED, -1]
    part = {
        "clusters": {"n_clusters": 1, "noise_fraction": 0.5},
        "silhouette": None,
        "index": {"threshold": None, "agreement": 1.0},
    }
    report, metrics = summarise_clusters(part, part)
    assert set(report) == {"raw", "transformer"}
    assert metrics == {
        f"{s}.{k}": {"value": v, "step": 0}
        for s in ("raw", "transformer")
        for k, v in (("n_clusters", 1.0), ("noise_fraction", 0.5), ("annoy_exact_agreement", 1.0))
    }


def _stand_in_embeddings(chunks: pd.DataFrame, dim: int = 128, seed: int = 0) -> pd.DataFrame:
    """A deterministic 128-d stand-in for the encoder's ``embeddings``: the chunks' standardised
    time means through a fixed random linear map, scaled ×3 (a space of another dimension and
    scale; tests the wiring, not the encoder)."""
    ids, values, padding = chunk_tensor(chunks)
    means = masked_time_mean(values, padding)
    means = (means - means.mean(axis=0)) / means.std(axis=0)
    weights = np.random.default_rng(seed).normal(0, 3 / np.sqrt(dim), (means.shape[1], dim))
    table = pd.DataFrame(means @ weights, columns=[f"e{i}" for i in range(dim)])
    return table.assign(chunk_id=ids)[["chunk_id", *table.columns]]


EMBEDDINGS_CATALOG = """
embeddings:
  type: pandas.ParquetDataset
  filepath: ${globals:data_root}/07_model_output/embeddings.parquet
"""


@pytest.mark.integration
def test_kedro_run_cluster_on_sind(sind_in_process, project_copy, run_kedro):
    """``kedro run --pipelines=cluster`` on the SinD sample: files, MLflow run, no ground truth
    (none is read: the stage has no ground-truth input)."""
    env = project_copy / "conf" / "cluster_itest"
    env.mkdir()
    (env / "globals.yml").write_text(
        "data_root: data/cluster_itest\nmlflow_experiment: ped_pipeline_cluster_itest\n"
    )
    (env / "catalog.yml").write_text(EMBEDDINGS_CATALOG)
    data = project_copy / "data" / "cluster_itest"
    for layer in ("05_model_input", "06_models", "07_model_output", "08_reporting"):
        (data / layer).mkdir(parents=True)
    sind_in_process.chunks.to_parquet(data / "05_model_input" / "chunks.parquet")
    sind_in_process.track_split.to_parquet(data / "05_model_input" / "track_split.parquet")
    _stand_in_embeddings(sind_in_process.chunks).to_parquet(
        data / "07_model_output" / "embeddings.parquet"
    )

    run_kedro(project_copy, "run", "--env=cluster_itest", "--pipelines=cluster")

    labels = pd.read_parquet(data / "07_model_output" / "cluster_labels.parquet")
    assert (
        labels["chunk_id"].is_unique and len(labels) == sind_in_process.chunks["chunk_id"].nunique()
    )
    history = labels["in_history"]
    for space in ("raw", "transformer"):
        assert (labels.loc[history, f"{space}_cluster"] >= -1).all()
        assert (labels.loc[~history, f"{space}_cluster"] == NOT_FITTED).all()
        assert (data / "06_models" / f"{space}_cluster_index.ann").is_file()
        assert (data / "06_models" / f"{space}_cluster_index.json").is_file()
        assert (data / "08_reporting" / f"{space}_pca.png").stat().st_size > 10_000
    report = json.loads((data / "08_reporting" / "cluster_report.json").read_text())
    assert "ground_truth" not in report["raw"]
    assert report["raw"]["index"]["agreement"] >= 0.99
    assert report["transformer"]["index"]["agreement"] >= 0.99
    assert pd.read_parquet(data / "07_model_output" / "raw_features.parquet").shape[1] == 7

    client = MlflowClient()
    experiment = client.get_experiment_by_name("ped_pipeline_cluster_itest")
    (run,) = client.search_runs([experiment.experiment_id])
    # kedro-mlflow prefixes each key with the dataset's name
    assert (
        run.data.metrics["cluster_metrics.raw.n_clusters"]
        == report["raw"]["clusters"]["n_clusters"]
    )
    assert run.data.params["cluster.hdbscan.min_samples"] == "10"  # conf/base (chosen on SinD)
    artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"cluster_report.json", "raw_pca.png", "transformer_pca.png"} <= artifacts


def test_small_demo_clusters_beat_a_random_relabelling(demo_in_process):
    """The cluster pipeline on the small demo (``demo_in_process``) and
    its ground truth (the cluster run through Kedro is the SinD test above)."""
    chunks = demo_in_process.chunks
    demo = {
        "chunks": chunks,
        "track_split": demo_in_process.track_split,
        "embeddings": _stand_in_embeddings(chunks),
        "demo_ground_truth_chunks": demo_in_process.ground_truth,
    }
    # ~280 history chunks: min_samples 30 finds no cluster there (the default demo of ~1,500
    # history chunks gives 12 with the paper's settings); 10 keeps the test small.
    catalog = _run(demo, _params(min_samples=10))

    labels = catalog.load("cluster_labels")
    assert labels["chunk_id"].is_unique and set(labels["chunk_id"]) == set(chunks["chunk_id"])
    assert (labels.loc[~labels["in_history"], "raw_cluster"] == NOT_FITTED).all()
    raw = catalog.load("cluster_report")["raw"]
    assert raw["clusters"]["n_clusters"] >= 2 and raw["index"]["agreement"] >= 0.99
    truth = catalog.load("demo_cluster_scores")["raw"]
    assert truth["available"]
    phase = truth["phase"]
    assert phase["ari"] > phase["ari_random_mean"] + 3 * phase["ari_random_std"]
    assert phase["purity"] > phase["purity_random_mean"]
    assert isinstance(catalog.load("raw_pca_figure"), Figure)
