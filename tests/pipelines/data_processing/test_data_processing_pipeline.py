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
from ped_pipeline.trajectories import SettingsError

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
    "raw_dir": "no_raw_dir_here",  # the context node finds no lights or maps: all unknown
    "context": {},
    "reachability.regions": {},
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


@pytest.mark.integration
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
    # Ids as docs/method.md §8 fixes them, the scenario tracks in test, no track on two sides.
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
    # Every row of the sample is in a chunk or in a listed dropped chunk (one 1-row remainder).
    rows_in = sum(len(pd.read_csv(p)) for p in sind_root.rglob("Ped_smoothed_tracks.csv"))
    assert report["ingest"]["rows_in"] == rows_in == report["ingest"]["rows_kept"]
    assert report["dropped_tracks"] == {}
    assert sum(report["chunking"]["dropped_chunks"].values()) == 1
    assert int((~chunks["is_padding"]).sum()) == rows_in - 1


@pytest.mark.integration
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


@pytest.mark.integration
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


# ------------------------------------------------------------------ nothing lost: crafted inputs
def data_rows(lines: list[str]) -> int:
    """Rows of a track file counted by hand: its non-blank lines after the header."""
    return sum(1 for line in lines[1:] if line.strip())


def edit(lines: list[str], line: int, column: str, value: str) -> list[str]:
    """A copy of ``lines`` with one field of 1-based ``line`` replaced."""
    out = list(lines)
    fields = out[line - 1].split(",")
    fields[out[0].split(",").index(column)] = value
    out[line - 1] = ",".join(fields)
    return out


@pytest.mark.integration
def test_crafted_recordings_through_the_cli_lose_no_row(
    project_copy, run_kedro, sind_root, tmp_path
):
    walk = (sind_root / "Tianjin/scenarios/cross_now/Ped_smoothed_tracks.csv").read_text()
    walk = walk.splitlines()  # 378 rows of one pedestrian
    extra = walk[:150] + ["", ""] + walk[150:]
    extra[100] += ",extra"  # line 101: an 11th field
    extra = edit(extra, 201, "x", "abc")  # line 201, after two blank lines
    odd = edit(edit(edit(walk, 10, "frame_id", "2309.5"), 20, "track_id", ""), 30, "x", "1e300")
    odd.append("P99,1,100.1,pedestrian,1.0,1.0,1.0,0.0,0.0,0.0")  # a single-row track
    files = {
        "A/header_only": walk[:1],
        "A/cars": [line.replace(",pedestrian,", ",car,") for line in walk[:21]],
        "A/extra": extra,
        "A/odd": odd,
    }
    raw = tmp_path / "raw"
    for recording, lines in files.items():
        (raw / recording).mkdir(parents=True)
        (raw / recording / "Ped_smoothed_tracks.csv").write_text("\n".join(lines) + "\n")
    (raw / "A/odd/old_Ped_smoothed_tracks.csv").write_text("\n".join(walk))  # a stray copy
    (raw / "A/meta_only").mkdir()
    (raw / "A/meta_only/recording_metas.csv").write_text("id\n1\n")

    result = run_kedro(
        project_copy, "run", "--pipelines=data_processing", f"--params=raw_dir={raw}"
    )
    data = project_copy / "data"
    quarantine = pd.read_parquet(data / "08_reporting/quarantine.parquet")
    chunks = pd.read_parquet(data / "05_model_input/chunks.parquet")
    report = json.loads((data / "08_reporting/data_processing_report.json").read_text())
    by_file = quarantine[quarantine["recording"] != "A/cars"]
    assert by_file[["recording", "row", "reason"]].values.tolist() == [
        ["A/extra", 101, "11 fields, expected 10 as the header"],
        ["A/extra", 201, "non-numeric x"],
        ["A/odd", 20, "empty track id"],
        ["A/odd", 10, "fractional frame_id 2309.5"],
        ["A/odd", 30, "|x| or |y| above ingest.max_abs_position=1e+07 m"],
    ]
    assert (quarantine["recording"] == "A/cars").sum() == 20
    assert sorted(report["ingest"]["recordings"]) == ["A/cars", "A/extra", "A/header_only", "A/odd"]
    assert report["ingest"]["recordings_without_pedestrians"] == ["A/cars", "A/header_only"]
    # One row: no motion known, so its causal velocity is 0 (docs/data.md, "Kinematics") and the
    # stationary filter drops it before chunking would.
    assert report["dropped_tracks"] == {"A/odd/P99": {"rows": 1, "reason": "stationary"}}
    # rows in = rows kept (in chunks) + rows quarantined + rows in listed dropped tracks (and chunks)
    rows_in = sum(data_rows(lines) for lines in files.values())
    in_chunks = int((~chunks["is_padding"]).sum())
    dropped = sum(t["rows"] for t in report["dropped_tracks"].values())
    dropped_chunks = sum(report["chunking"]["dropped_chunks"].values())
    assert rows_in == in_chunks + len(quarantine) + dropped + dropped_chunks
    assert report["ingest"]["rows_in"] == rows_in
    assert result.returncode == 0
    said = (project_copy / "info.log").read_text()  # the log, one record a line
    assert "skipped A/odd/old_Ped_smoothed_tracks.csv (not named exactly" in said
    assert "skipped A/meta_only/ (no recording in it)" in said
    assert "2 recording(s) without a pedestrian row: A/cars, A/header_only" in said


@pytest.mark.integration
def test_user_errors_stop_the_run_naming_the_parameter_or_files(
    project_copy, run_kedro, sind_root, tmp_path
):
    cases = [
        (f"raw_dir={sind_root},frame_rate=abc", "frame_rate='abc' must be a positive number"),
        (
            f"raw_dir={sind_root},chunking.min_chunk_length=100",
            "chunking.min_chunk_length=100 is above chunking.chunk_length=50",
        ),
    ]
    xy = tmp_path / "xy"
    xy.mkdir()
    walk = pd.read_csv(sind_root / "Tianjin/scenarios/cross_now/Ped_smoothed_tracks.csv")
    (xy / "walk.txt").write_text(
        "\n".join(f"{r.frame_id} 1 {r.x} {r.y}" for r in walk.itertuples())  # 10 Hz data
    )
    cases.append(
        (f"raw_dir={xy},raw_format=xy,frame_rate=1000", "walk: frame_rate=1000 makes a tenth")
    )
    twins = tmp_path / "twins" / "eth"
    twins.mkdir(parents=True)
    (twins / "seq_01.txt").write_text("0 1 0 0\n1 1 0.1 0\n")
    (twins / "seq_01.csv").write_text("0,2,0,0\n1,2,0.1,0\n")
    cases.append(
        (
            f"raw_dir={twins.parent},raw_format=xy",
            "eth/seq_01.csv and eth/seq_01.txt would both be recording 'eth/seq_01'",
        )
    )
    for params, message in cases:
        result = run_kedro(
            project_copy, "run", "--pipelines=data_processing", f"--params={params}", check=False
        )
        assert result.returncode != 0, params
        assert message in output(result), params
        assert not (project_copy / "data/03_primary/tracks.parquet").exists(), params


def test_settings_are_checked_before_any_file_is_read(tmp_path):
    read = []
    raw = {"A/r": lambda: read.append("A/r") or ""}
    params = {**PARAMS, "chunking": {"chunk_length": 50, "min_chunk_length": 100}}
    pipeline = create_pipeline()
    catalog = DataCatalog({"raw_recordings": MemoryDataset(raw, copy_mode="assign")})
    for key, value in params.items():
        catalog[f"params:{key}"] = value
    with pytest.raises(SettingsError, match="chunking.min_chunk_length=100"):
        SequentialRunner().run(pipeline, catalog)
    assert read == []


def test_recordings_dataset_reads_exact_names_and_keeps_keys_unique(tmp_path, caplog):
    (tmp_path / "A/r").mkdir(parents=True)
    (tmp_path / "A/r/Ped_smoothed_tracks.csv").write_text("x")
    (tmp_path / "A/r/old_Ped_smoothed_tracks.csv").write_text("x")
    (tmp_path / "A/empty").mkdir()
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden/Ped_smoothed_tracks.csv").write_text("x")
    with caplog.at_level("INFO", logger="ped_pipeline.datasets.recordings"):
        assert sorted(RecordingsDataset(str(tmp_path)).load()) == ["A/r"]
    said = caplog.text
    assert "skipped A/r/old_Ped_smoothed_tracks.csv (not named exactly" in said
    assert "skipped A/empty/ (no recording in it)" in said
    assert "skipped .hidden (hidden)" in said

    xy = tmp_path / "xy" / "eth"
    xy.mkdir(parents=True)
    (xy / "seq_01.txt").write_text("0 1 0 0\n")
    (xy / "seq_02.csv").write_text("0,1,0,0\n")
    assert sorted(RecordingsDataset(str(xy.parent), "").load()) == ["eth/seq_01", "eth/seq_02"]
    (xy / "seq_01.csv").write_text("0,2,0,0\n")
    with pytest.raises(
        Exception, match="eth/seq_01.csv and eth/seq_01.txt would both be recording 'eth/seq_01'"
    ):
        RecordingsDataset(str(xy.parent), "").load()
