"""The data_processing pipeline: in memory with SequentialRunner, and as real sessions on SinD."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from kedro.io import DataCatalog, MemoryDataset
from kedro.runner import SequentialRunner
from kedro_datasets.pickle import PickleDataset

from ped_pipeline.datasets.recordings import RecordingsDataset
from ped_pipeline.pipelines.data_processing import create_pipeline

PARAMS = {
    "raw_format": "sind",
    "frame_rate": 10.0,
    "dt": 0.1001,
    "strict": False,
    "intersections": {},
    "ingest": {"savgol_window": 7, "savgol_order": 2, "gap_factor": 1.5},
    "filter": {"stationary_rule": "both", "max_speed_below": None},
    "chunking": {"chunk_length": 50, "min_chunk_length": 2},
    "split": {
        "fractions": {"train": 0.7, "validation": 0.2, "test": 0.1},
        "seed": 3,
        "test_recordings": ["B/*"],
    },
}


def expected_counts(csv: pd.DataFrame) -> dict[str, int]:
    """Chunk counts computed straight from a SinD track file, without the project's code."""
    moving = csv.groupby("track_id")[["vx", "vy"]].agg(lambda c: (c != 0).any()).any(axis=1)
    rows = csv.groupby("track_id").size()[moving]
    return {
        "tracks": int(len(rows)),
        "full": int((rows // 50).sum()),
        "padded": int((rows % 50 >= 2).sum()),
    }


def output(result) -> str:
    """What the user saw, with the console's line wrapping undone."""
    return " ".join((result.stdout + result.stderr).replace("│", " ").split())


def run_in_memory(raw: dict[str, str], folder) -> dict:
    """Run the pipeline on an in-memory catalog; every output is kept (pickled) for the asserts."""
    pipeline = create_pipeline()
    catalog = DataCatalog(
        {"raw_recordings": MemoryDataset({k: (lambda t=t: t) for k, t in raw.items()})}
    )
    for name in pipeline.all_outputs():
        catalog[name] = PickleDataset(filepath=str(folder / f"{name}.pkl"))
    for key, value in PARAMS.items():
        catalog[f"params:{key}"] = value
    SequentialRunner().run(pipeline, catalog)
    return {name: catalog[name].load() for name in pipeline.all_outputs()}


def test_pipeline_in_memory_on_sind_files(sind_root, tmp_path):
    files = {
        "A/rec": (
            sind_root / "Changchun/changchun_pudong_507_009/Ped_smoothed_tracks.csv"
        ).read_text(),
        "B/held": (sind_root / "Tianjin/scenarios/cross_now/Ped_smoothed_tracks.csv").read_text(),
    }
    out = run_in_memory(files, tmp_path)
    chunks, split = out["chunks"], out["track_split"]
    expected = expected_counts(
        pd.read_csv(sind_root / "Changchun/changchun_pudong_507_009/Ped_smoothed_tracks.csv")
    )
    a = chunks[chunks["recording"] == "A/rec"].drop_duplicates("chunk_id")
    padded = a["chunk_id"].isin(chunks.loc[chunks["is_padding"], "chunk_id"])
    assert (int((~padded).sum()), int(padded.sum())) == (expected["full"], expected["padded"])
    assert split.loc[split["recording"] == "B/held", "split"].unique().tolist() == ["test"]
    report = out["data_processing_report"]
    assert report["chunking"]["chunks"] == chunks["chunk_id"].nunique()
    assert out["data_processing_metrics"]["chunks"]["value"] == report["chunking"]["chunks"]


def test_sind_environment_end_to_end(sind_processed, sind_root):
    chunks, split, tracks = sind_processed.chunks, sind_processed.track_split, sind_processed.tracks
    for path in sorted(sind_root.rglob("Ped_smoothed_tracks.csv")):
        recording = path.parent.relative_to(sind_root).as_posix()
        expected = expected_counts(pd.read_csv(path))
        mine = chunks[chunks["recording"] == recording]
        padded_ids = set(mine.loc[mine["is_padding"], "chunk_id"])
        ids = set(mine["chunk_id"])
        assert (
            tracks.loc[tracks["recording"] == recording, "track_id"].nunique() == expected["tracks"]
        ), recording
        assert (len(ids - padded_ids), len(padded_ids)) == (expected["full"], expected["padded"]), (
            recording
        )
    # Ids as METHOD.md §8 fixes them, the scenario tracks in test, no track on two sides.
    row = chunks[
        (chunks["chunk_id"] == "Tianjin/scenarios/cross_illegal/P18#4") & ~chunks["is_padding"]
    ]
    assert (row["frame"].min(), row["frame"].max()) == (2425, 2474)
    assert set(chunks["intersection"]) == {"Changchun", "Chongqing", "Tianjin"}
    scenarios = split[split["recording"].str.startswith("Tianjin/scenarios/")]
    assert len(scenarios) == 3 and (scenarios["split"] == "test").all()
    assert split["track_id"].is_unique
    assert set(split["track_id"]) == set(chunks["track_id"])
    assert sind_processed.quarantine.empty
    report = json.loads(
        (sind_processed.data_root / "08_reporting" / "data_processing_report.json").read_text()
    )
    assert report["split"]["tracks"] == split["split"].value_counts().to_dict()


def test_unseen_recording_and_xy_folder_ingest_without_code_change(
    project_copy, run_kedro, sind_root, tmp_path
):
    raw = tmp_path / "raw"
    (raw / "Xian" / "new_rec").mkdir(parents=True)
    shutil.copy(
        sind_root / "Chongqing/6_22_NR_1/Ped_smoothed_tracks.csv",
        raw / "Xian/new_rec/Ped_smoothed_tracks.csv",
    )
    run_kedro(project_copy, "run", "--pipelines=data_processing", f"--params=raw_dir={raw}")
    chunks = pd.read_parquet(project_copy / "data/05_model_input/chunks.parquet")
    assert chunks["track_id"].str.startswith("Xian/new_rec/P").all()
    assert set(chunks["intersection"]) == {"Xian"}

    xy = tmp_path / "xy" / "campus"
    xy.mkdir(parents=True)
    t = np.arange(0, 60) / 2.5
    (xy / "day1.txt").write_text(
        "\n".join(f"{i * 10} 1 {1.3 * s:.4f} 0.0" for i, s in enumerate(t))
    )
    (xy / "day2.csv").write_text(
        "frame,id,x,y\n" + "\n".join(f"{i * 10},2,0.0,{1.1 * s:.4f}" for i, s in enumerate(t))
    )
    run_kedro(
        project_copy,
        "run",
        "--pipelines=data_processing",
        f"--params=raw_dir={xy.parent},raw_format=xy,frame_rate=25",
    )
    tracks = pd.read_parquet(project_copy / "data/03_primary/tracks.parquet")
    assert sorted(tracks["track_id"].unique()) == ["campus/day1/1", "campus/day2/2"]
    speed = np.hypot(tracks["vx"], tracks["vy"]).groupby(tracks["track_id"]).median()
    np.testing.assert_allclose(speed.to_numpy(), [1.3, 1.1], rtol=1e-3)


def test_bad_raw_dir_and_strict_mode_give_clear_messages(project_copy, run_kedro, tmp_path):
    missing = run_kedro(
        project_copy,
        "run",
        "--pipelines=data_processing",
        f"--params=raw_dir={tmp_path / 'nowhere'}",
        check=False,
    )
    assert missing.returncode != 0
    assert "does not exist" in output(missing)
    empty = tmp_path / "empty"
    empty.mkdir()
    result = run_kedro(
        project_copy, "run", "--pipelines=data_processing", f"--params=raw_dir={empty}", check=False
    )
    assert "holds no recording" in output(result)

    bad = tmp_path / "bad" / "A" / "r"
    bad.mkdir(parents=True)
    (bad / "Ped_smoothed_tracks.csv").write_text(
        "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,ax,ay\n"
        "P1,0,0.0,pedestrian,0,0,1,0,0,0\nP1,1,100.1,pedestrian,oops,0,1,0,0,0\nP1,2,200.2,pedestrian,0.2,0,1,0,0,0\n"
    )
    run_kedro(
        project_copy, "run", "--pipelines=data_processing", f"--params=raw_dir={bad.parent.parent}"
    )
    quarantine = pd.read_parquet(project_copy / "data/08_reporting/quarantine.parquet")
    assert quarantine[["file", "row", "reason"]].values.tolist() == [
        ["A/r/Ped_smoothed_tracks.csv", 3, "non-numeric x"]
    ]
    strict = run_kedro(
        project_copy,
        "run",
        "--pipelines=data_processing",
        f"--params=raw_dir={bad.parent.parent},strict=true",
        check=False,
    )
    assert strict.returncode != 0
    assert "A/r/Ped_smoothed_tracks.csv, row 3: non-numeric x" in output(strict)


def test_recordings_dataset_round_trip(tmp_path):
    dataset = RecordingsDataset(str(tmp_path), "Ped_smoothed_tracks.csv")
    frame = pd.DataFrame({"track_id": ["P1"], "frame_id": [0]})
    dataset.save({"City/rec_1": frame, "City/rec_2": frame})
    loaded = dataset.load()
    assert sorted(loaded) == ["City/rec_1", "City/rec_2"]
    assert loaded["City/rec_1"]().splitlines() == ["track_id,frame_id", "P1,0"]
    dataset.save({"City/rec_2": frame})  # a smaller set of recordings leaves no stale one
    assert sorted(dataset.load()) == ["City/rec_2"]
    dataset.save({})
    assert sorted(dataset.load()) == ["City/rec_2"]
    with pytest.raises(Exception, match="does not exist"):
        RecordingsDataset(str(tmp_path / "missing")).load()
