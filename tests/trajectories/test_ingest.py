"""Ingest of both raw formats and every bad-input case, on hand-made files."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.trajectories import DT, InputDataError, ingest_recordings, intersection_of

HEADER = "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,ax,ay"


def sind_text(rows: list[tuple]) -> str:
    lines = [HEADER] + [
        f"{tid},{f},{f * 100.1001},pedestrian,{x},{y},{vx},{vy},0.0,0.0"
        for tid, f, x, y, vx, vy in rows
    ]
    return "\n".join(lines) + "\n"


def walk(track: str, frames: range, vx: float = 1.0) -> list[tuple]:
    return [(track, f, f * DT * vx, 2.0, vx, 0.1) for f in frames]


def ingest(files: dict[str, str], **kwargs):
    return ingest_recordings({name: (lambda t=text: t) for name, text in files.items()}, **kwargs)


def test_sind_ids_times_and_intersection():
    tracks, quarantine, report = ingest({"Chongqing/rec_1": sind_text(walk("P3", range(10, 15)))})
    assert quarantine.empty
    assert tracks["track_id"].unique().tolist() == ["Chongqing/rec_1/P3"]
    assert (tracks["intersection"] == "Chongqing").all()
    assert (tracks["recording"] == "Chongqing/rec_1").all()
    np.testing.assert_allclose(tracks["t"], np.arange(10, 15) * 0.1001001)
    assert report["Chongqing/rec_1"]["tracks"] == 1


def test_conf_mapping_overrides_the_intersection():
    mapping = {"Tianjin": {"recordings": ["scenarios/*"]}}
    assert intersection_of("scenarios/cross_now", mapping) == "Tianjin"
    assert intersection_of("Chongqing/x", mapping) == "Chongqing"


def test_frame_gap_splits_a_track_into_parts():
    text = sind_text(walk("P3", range(0, 5)) + walk("P3", range(8, 12)) + walk("P3", range(20, 22)))
    tracks, _, report = ingest({"A/r": text})
    sizes = tracks.groupby("track_id").size().to_dict()
    assert sizes == {"A/r/P3": 5, "A/r/P3~1": 4, "A/r/P3~2": 2}
    assert report["A/r"]["gap_splits"] == 2


@pytest.mark.parametrize(
    ("mutate", "reason", "line"),
    [
        (
            lambda rows: rows.__setitem__(2, rows[2].replace(",0.1,", ",abc,", 1)),
            "non-numeric vy",
            3,
        ),
        (
            lambda rows: rows.__setitem__(3, rows[3].replace(",0.1,", ",nan,", 1)),
            "NaN or inf in vy",
            4,
        ),
        (
            lambda rows: rows.__setitem__(1, rows[1].replace(",0.1,", ",inf,", 1)),
            "NaN or inf in vy",
            2,
        ),
        (lambda rows: rows.insert(3, rows[2]), "duplicate (track, frame) row", 4),
    ],
    ids=["non-numeric", "nan", "inf", "duplicate"],
)
def test_bad_rows_are_quarantined_with_file_row_and_reason(mutate, reason, line):
    rows = sind_text(walk("P1", range(6))).splitlines()
    mutate(rows)
    text = "\n".join(rows)
    tracks, quarantine, _ = ingest({"A/r": text})
    assert quarantine[["file", "row", "reason"]].values.tolist() == [
        ["A/r/Ped_smoothed_tracks.csv", line, reason]
    ]
    assert len(tracks) + len(quarantine) == len(rows) - 1  # every data row is kept or quarantined
    with pytest.raises(
        InputDataError, match=re.escape(f"A/r/Ped_smoothed_tracks.csv, row {line}: {reason}")
    ):
        ingest({"A/r": text}, strict=True)


def test_non_increasing_timestamp_is_quarantined():
    rows = sind_text(walk("P1", range(6))).splitlines()
    fields = rows[4].split(",")
    fields[2] = "1.0"  # line 5 (frame 3) stamped before frame 2
    rows[4] = ",".join(fields)
    tracks, quarantine, _ = ingest({"A/r": "\n".join(rows)})
    assert quarantine[["row", "reason"]].values.tolist() == [
        [5, "non-increasing timestamp within its track"]
    ]
    assert 3 not in tracks["frame"].tolist()


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "empty file"),
        ("track_id,frame_id,x,y\nP1,0,1,2\n", "missing columns: timestamp_ms, vx, vy, ax, ay"),
        ('track_id,frame_id\n"P1,0\n', "unreadable"),
    ],
    ids=["empty", "missing-columns", "unreadable"],
)
def test_bad_files_are_quarantined_whole_and_the_run_goes_on(text, reason):
    good = sind_text(walk("P1", range(4)))
    tracks, quarantine, _ = ingest({"A/bad": text, "A/good": good})
    assert tracks["recording"].unique().tolist() == ["A/good"]
    assert quarantine["file"].tolist() == ["A/bad/Ped_smoothed_tracks.csv"]
    assert quarantine["reason"].iloc[0].startswith(reason)
    assert quarantine["row"].isna().all()
    with pytest.raises(InputDataError, match=rf"A/bad/Ped_smoothed_tracks.csv: {reason[:10]}"):
        ingest({"A/bad": text, "A/good": good}, strict=True)


def test_unreadable_bytes_are_quarantined(tmp_path):
    path = tmp_path / "broken.csv"
    path.write_bytes(b"\xff\xfe\x00garbage\x81")
    good = sind_text(walk("P1", range(4)))
    tracks, quarantine, _ = ingest_recordings({"A/broken": path.read_text, "A/good": lambda: good})
    assert quarantine["reason"].str.startswith("unreadable").tolist() == [True]
    assert len(tracks) == 4


def test_nothing_valid_anywhere_is_a_clear_error():
    with pytest.raises(InputDataError, match="no valid sample"):
        ingest({"A/bad": ""})


def test_xy_format_resampled_differentiated_and_split_at_gap():
    # 2.5 frames per second; agent 7 walks 1.2 m/s along x, with a gap of 2 s after frame 20.
    frames = np.r_[0:21, 26:41]
    t = frames / 2.5
    lines = ["frame agent x y"] + [
        f"{f} 7 {1.2 * s:.6f} {0.5:.6f}" for f, s in zip(frames, t, strict=True)
    ]
    tracks, quarantine, report = ingest(
        {"eth/seq": "\n".join(lines)}, raw_format="xy", frame_rate=2.5
    )
    assert quarantine.empty
    assert report["eth/seq"]["gap_splits"] == 1
    parts = tracks.groupby("track_id")
    assert sorted(parts.groups) == ["eth/seq/7", "eth/seq/7~1"]
    np.testing.assert_allclose(np.diff(tracks["t"].to_numpy()[: parts.size()["eth/seq/7"]]), DT)
    first = tracks[tracks["track_id"] == "eth/seq/7"]
    assert first["t"].iloc[0] == 0.0 and first["t"].iloc[-1] <= 8.0 + 1e-9
    np.testing.assert_allclose(first["x"], 1.2 * first["t"], atol=1e-9)
    np.testing.assert_allclose(first["vx"], 1.2, atol=1e-6)
    np.testing.assert_allclose(first[["vy", "ax", "ay"]], 0.0, atol=1e-6)


def test_xy_comma_separated_without_header():
    text = "\n".join(f"{f},3,{0.1 * f},{-0.2 * f}" for f in range(30))
    tracks, _, _ = ingest({"walk": text}, raw_format="xy", frame_rate=10)
    assert tracks["track_id"].unique().tolist() == ["walk/3"]
    assert len(tracks) == int(2.9 // DT) + 1  # the grid k·dt inside [0, 2.9] s
    np.testing.assert_allclose(tracks["vy"], -2.0, rtol=1e-6)  # −0.2 m per frame at 10 frames/s


def test_xy_with_too_few_columns_is_quarantined():
    tracks, quarantine, _ = ingest(
        {"bad": "1 2 3\n4 5 6\n", "good": "0 1 0 0\n1 1 0.1 0\n"}, raw_format="xy", frame_rate=10
    )
    assert quarantine["reason"].str.startswith("missing columns").tolist() == [True]
    assert tracks["recording"].unique().tolist() == ["good"]


def test_unknown_format_is_named():
    with pytest.raises(ValueError, match="raw_format='csv'"):
        ingest({"a": "x"}, raw_format="csv")


def test_report_counts_add_up():
    rows = sind_text(walk("P1", range(6)) + walk("P2", range(3))).splitlines()
    rows[2] = rows[2].replace("pedestrian,0.0", "pedestrian,zz", 1)
    tracks, quarantine, report = ingest({"A/r": "\n".join(rows)})
    assert report["A/r"]["rows_in_file"] == 9
    assert report["A/r"]["rows"] + len(quarantine) == 9
    assert isinstance(tracks, pd.DataFrame)
