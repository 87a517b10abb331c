"""The demo_data pipeline: its nodes, its catalog datasets, and the demo ingested by data_processing."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from kedro.config import OmegaConfigLoader
from kedro.io import DataCatalog
from kedro.runner import SequentialRunner

from ped_pipeline.demo import DemoConfig
from ped_pipeline.errors import UserError
from ped_pipeline.pipelines.demo_data import create_pipeline
from ped_pipeline.pipelines.demo_data.nodes import (
    SIND_COLUMNS,
    demo_ground_truth,
    demo_recordings,
    generate_demo_data,
)
from ped_pipeline.selection import regions
from ped_pipeline.settings import CONFIG_LOADER_ARGS

PROJECT = Path(__file__).resolve().parents[3]
SMALL = {"seed": 11, "n_pedestrians": 40, "n_recordings": 2, "recording_duration_s": 300.0}
DEMO_FILES = (
    "Demo/demo_001/Traffic_Lights.csv",
    "Demo/demo_002/Traffic_Lights.csv",
    "Demo/regions.geojson",
    "ground_truth_frames.parquet",
    "ground_truth_chunks.parquet",
)
RECORDINGS = ("Demo/demo_001/Ped_smoothed_tracks.csv", "Demo/demo_002/Ped_smoothed_tracks.csv")


def project_config(runtime_params: dict[str, Any] | None = None) -> tuple[dict, dict]:
    """The project's base parameters and catalog, resolved as a Kedro session resolves them."""
    loader = OmegaConfigLoader(
        conf_source=str(PROJECT / "conf"), runtime_params=runtime_params or {}, **CONFIG_LOADER_ARGS
    )
    return loader["parameters"], loader["catalog"]


def param_datasets(params: dict) -> dict[str, Any]:
    """``params:<key>`` for every (nested) parameter, as KedroContext feeds them."""
    feed: dict[str, Any] = {"parameters": params}

    def add(name: str, value: Any) -> None:
        feed[f"params:{name}"] = value
        if isinstance(value, dict):
            for key, inner in value.items():
                add(f"{name}.{key}", inner)

    for key, value in params.items():
        add(key, value)
    return feed


def run(pipeline, runtime_params: dict[str, Any] | None = None) -> DataCatalog:
    """Run ``pipeline`` in the current folder on the project's file datasets (MLflow ones in memory)."""
    params, catalog_config = project_config(runtime_params)
    params["demo"] = {**params["demo"], **SMALL}
    wanted = pipeline.datasets()
    files = {
        name: config
        for name, config in catalog_config.items()
        if name in wanted and not str(config.get("type", "")).startswith("kedro_mlflow")
    }
    catalog = DataCatalog.from_config(files)
    for name, value in param_datasets(params).items():
        catalog[name] = value
    SequentialRunner().run(pipeline, catalog)
    return catalog


def digests(root: Path, names: tuple[str, ...]) -> dict[str, str]:
    return {name: hashlib.sha256((root / name).read_bytes()).hexdigest() for name in names}


@pytest.fixture(scope="module")
def small_tracks() -> pd.DataFrame:
    tracks, _, _ = generate_demo_data({**SMALL, "output_dir": "unused"})
    return tracks


def test_recordings_are_sind_tables_when_raw_dir_is_the_demo_folder(
    small_tracks, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    recordings = demo_recordings(
        small_tracks, str(tmp_path / "data/01_raw/demo"), "data/01_raw/demo"
    )
    assert sorted(recordings) == ["Demo/demo_001", "Demo/demo_002"]
    table = recordings["Demo/demo_001"]
    assert tuple(table.columns) == SIND_COLUMNS
    assert (
        table["track_id"].str.fullmatch(r"P\d+").all()
        and (table["agent_type"] == "pedestrian").all()
    )
    assert sum(len(t) for t in recordings.values()) == len(small_tracks)


def test_recordings_refuse_a_raw_dir_that_is_not_the_demo_folder(small_tracks):
    with pytest.raises(UserError, match="raw_dir=data/sind/01_raw is not the demo folder"):
        demo_recordings(small_tracks, "data/sind/01_raw", "data/01_raw/demo")


def test_generator_node_gives_lights_per_recording_and_valid_regions():
    tracks, lights, demo_regions = generate_demo_data({**SMALL, "output_dir": "unused"})
    assert sorted(lights) == sorted(tracks["recording"].unique())
    assert regions.validate_regions(demo_regions, "demo") == demo_regions
    with pytest.raises(ValueError, match="unknown parameter"):
        generate_demo_data({**SMALL, "pedestrians": 3})


def test_ground_truth_node_chunks_like_data_processing(small_tracks):
    frames, chunks = demo_ground_truth(small_tracks, {"chunk_length": 50, "min_chunk_length": 2})
    assert list(frames.columns[:3]) == ["track_id", "frame", "phase"]
    assert len(frames) == len(small_tracks)
    rows = small_tracks.groupby("track_id").size()
    assert len(chunks) == int((rows // 50 + (rows % 50 >= 2)).sum())
    assert chunks["chunk_id"].str.fullmatch(r"Demo/demo_00\d/P\d+#\d+").all()


def test_base_parameters_are_the_generator_defaults():
    params, _ = project_config()
    demo = {k: v for k, v in params["demo"].items() if k != "output_dir"}
    assert DemoConfig.from_params(demo) == DemoConfig()
    assert params["demo"]["output_dir"] == "data/01_raw/demo" == params["raw_dir"]


def test_demo_ingested_by_data_processing_gives_the_expected_chunks(tmp_path, monkeypatch):
    from ped_pipeline.pipelines.data_processing import create_pipeline as data_processing

    monkeypatch.chdir(tmp_path)
    catalog = run(create_pipeline() + data_processing())
    generated = catalog.load("demo_ground_truth_frames")  # one row per generated sample
    rows = generated.groupby("track_id").size()
    expected = int((rows // 50 + (rows % 50 >= 2)).sum())  # ceil(len/50), minus 1-row remainders
    chunks = catalog.load("chunks")
    assert chunks["chunk_id"].nunique() == expected
    assert catalog.load("tracks")["track_id"].nunique() == SMALL["n_pedestrians"]  # none stationary
    truth = catalog.load("demo_ground_truth_chunks")
    assert set(truth["chunk_id"]) == set(chunks["chunk_id"])
    assert set(chunks["intersection"]) == {"Demo"}
    demo = tmp_path / "data/01_raw/demo"
    assert all((demo / name).is_file() for name in (*DEMO_FILES, *RECORDINGS))


def test_written_regions_file_is_accepted_by_the_oracles_loader(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run(create_pipeline())
    _, catalog = project_config()
    path = catalog["demo_regions"]["filepath"]
    loaded = regions.Regions.from_geojson(regions.load_regions(tmp_path / path))
    assert sorted(loaded.arms) == ["E", "N", "S", "W"]


def test_same_seed_gives_byte_identical_files_and_raw_dir_elsewhere_is_refused(
    tmp_path, monkeypatch
):
    first, second = tmp_path / "first", tmp_path / "second"
    for folder in (first, second):
        folder.mkdir()
        monkeypatch.chdir(folder)
        run(create_pipeline())
    demo_first, demo_second = first / "data/01_raw/demo", second / "data/01_raw/demo"
    files = (*DEMO_FILES, *RECORDINGS)
    assert digests(demo_first, files) == digests(demo_second, files)
    elsewhere = tmp_path / "user_data"
    with pytest.raises(UserError, match="is not the demo folder"):
        run(create_pipeline(), {"raw_dir": str(elsewhere)})
    assert not elsewhere.exists()


@pytest.mark.integration
def test_kedro_run_generates_the_demo_through_the_catalog(project_copy, run_kedro):
    params = ",".join(f"demo.{k}={v}" for k, v in SMALL.items())
    run_kedro(project_copy, "run", "--pipelines=demo_data", f"--params={params}")
    demo = project_copy / "data/01_raw/demo"
    assert all((demo / name).is_file() for name in (*DEMO_FILES, *RECORDINGS))
    lights = pd.read_csv(demo / "Demo/demo_001/Traffic_Lights.csv")
    assert list(lights.columns[:2]) == ["RawFrameID", "timestamp(ms)"]
    tracks = pd.read_csv(demo / "Demo/demo_001/Ped_smoothed_tracks.csv")
    assert tuple(tracks.columns) == SIND_COLUMNS
