"""Ingest of both raw formats and every bad-input case, on hand-made files."""

from __future__ import annotations

import re

import numpy as np
import pytest

from ped_pipeline.trajectories import (
    DT,
    IngestSettings,
    InputDataError,
    SettingsError,
    ingest_recordings,
    intersection_of,
)

HEADER = "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,ax,ay"


def sind_text(rows: list[tuple]) -> str:
    lines = [HEADER] + [
        f"{tid},{f},{f * 100.1001},pedestrian,{x},{y},{vx},{vy},0.0,0.0"
        for tid, f, x, y, vx, vy in rows
    ]
    return "\n".join(lines) + "\n"


def walk(track: str, frames: range, vx: float = 1.0) -> list[tuple]:
    return [(track, f, f * DT * vx, 2.0, vx, 0.1) for f in frames]


def ingest(files: dict[str, str], **settings):
    """Ingest in-memory files with ``IngestSettings(**settings)`` (xy files: no track file name)."""
    suffix = "" if settings.get("raw_format") == "xy" else "Ped_smoothed_tracks.csv"
    return ingest_recordings(
        {name: (lambda t=text: t) for name, text in files.items()},
        IngestSettings(**settings),
        suffix=suffix,
    )


def test_sind_ids_times_and_intersection():
    tracks, quarantine, report = ingest({"Chongqing/rec_1": sind_text(walk("P3", range(10, 15)))})
    assert quarantine.empty
    assert tracks["track_id"].unique().tolist() == ["Chongqing/rec_1/P3"]
    assert (tracks["intersection"] == "Chongqing").all()
    assert (tracks["recording"] == "Chongqing/rec_1").all()
    np.testing.assert_allclose(tracks["t"], np.arange(10, 15) * 0.1001001)
    assert report["recordings"]["Chongqing/rec_1"]["tracks"] == 1


def test_conf_mapping_overrides_the_intersection():
    mapping = {"Tianjin": {"recordings": ["scenarios/*"]}}
    assert intersection_of("scenarios/cross_now", mapping) == "Tianjin"
    assert intersection_of("Chongqing/x", mapping) == "Chongqing"


def test_frame_gap_splits_a_track_into_parts():
    text = sind_text(walk("P3", range(0, 5)) + walk("P3", range(8, 12)) + walk("P3", range(20, 22)))
    tracks, _, report = ingest({"A/r": text})
    sizes = tracks.groupby("track_id").size().to_dict()
    assert sizes == {"A/r/P3": 5, "A/r/P3~1": 4, "A/r/P3~2": 2}
    assert report["recordings"]["A/r"]["gap_splits"] == 2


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
        (HEADER + ",x\nP1,0,0,pedestrian,1,2,0,0,0,0,1\n", "columns twice: ['x']"),
    ],
    ids=["empty", "missing-columns", "column-twice"],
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
    tracks, quarantine, report = ingest_recordings(
        {"A/broken": path.read_text, "A/good": lambda: good}
    )
    assert quarantine["reason"].str.startswith("unreadable").tolist() == [True]
    assert len(tracks) == 4
    assert report["recordings"]["A/broken"]["file_quarantined"]


def test_nothing_valid_anywhere_is_a_clear_error():
    with pytest.raises(InputDataError, match="no valid sample"):
        ingest({"A/bad": ""})


@pytest.mark.parametrize("kinematics", ["causal", "dataset"])
def test_xy_format_resampled_differentiated_and_split_at_gap(kinematics):
    # 2.5 frames per second; agent 7 walks 1.2 m/s along x, with a gap of 2 s after frame 20.
    frames = np.r_[0:21, 26:41]
    t = frames / 2.5
    lines = ["frame agent x y"] + [
        f"{f} 7 {1.2 * s:.6f} {0.5:.6f}" for f, s in zip(frames, t, strict=True)
    ]
    tracks, quarantine, report = ingest(
        {"eth/seq": "\n".join(lines)}, raw_format="xy", frame_rate=2.5, kinematics=kinematics
    )
    assert quarantine.empty
    assert report["recordings"]["eth/seq"]["gap_splits"] == 1
    parts = tracks.groupby("track_id")
    assert sorted(parts.groups) == ["eth/seq/7", "eth/seq/7~1"]
    np.testing.assert_allclose(np.diff(tracks["t"].to_numpy()[: parts.size()["eth/seq/7"]]), DT)
    first = tracks[tracks["track_id"] == "eth/seq/7"]
    assert first["t"].iloc[0] == 0.0 and first["t"].iloc[-1] <= 8.0 + 1e-9
    np.testing.assert_allclose(first["x"], 1.2 * first["t"], atol=1e-9)
    # causal: a track's first row has one position, so no velocity (0; docs/data.md "Kinematics")
    moving = first.iloc[1:] if kinematics == "causal" else first
    np.testing.assert_allclose(moving["vx"], 1.2, atol=1e-6)
    np.testing.assert_allclose(first[["vy", "ax", "ay"]], 0.0, atol=1e-6)


def test_xy_comma_separated_without_header():
    text = "\n".join(f"{f},3,{0.1 * f},{-0.2 * f}" for f in range(30))
    tracks, _, _ = ingest({"walk": text}, raw_format="xy", frame_rate=10)
    assert tracks["track_id"].unique().tolist() == ["walk/3"]
    assert len(tracks) == int(2.9 // DT) + 1  # the grid k·dt inside [0, 2.9] s
    # −0.2 m per frame at 10 frames/s, from row 1 on (row 0 has no earlier position)
    np.testing.assert_allclose(tracks["vy"].iloc[1:], -2.0, rtol=1e-6)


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
    fields = rows[2].split(",")
    fields[4] = "zz"  # x of line 3
    rows[2] = ",".join(fields)
    tracks, quarantine, report = ingest({"A/r": "\n".join(rows)})
    counts = report["recordings"]["A/r"]
    assert (counts["rows_in"], counts["rows_kept"], counts["rows_quarantined"]) == (9, 8, 1)
    assert len(tracks) == 8 and len(quarantine) == 1


# ------------------------------------------------------------------ nothing lost, nothing crashes
SCENARIO = "Tianjin/scenarios/not_cross/Ped_smoothed_tracks.csv"  # 1,666 rows, one pedestrian


def data_rows(text: str, header: bool = True) -> int:
    """Rows of a track file counted by hand: its non-blank lines after the header."""
    return max(sum(1 for line in text.splitlines() if line.strip()) - int(header), 0)


def assert_rows_balance(files: dict[str, str], tracks, quarantine, report, xy=False) -> None:
    """rows in = rows kept + rows quarantined + rows in listed dropped tracks, counted apart.

    Rows in and quarantined rows come from the files and the quarantine table; SinD keeps one
    sample per row kept (xy resamples, so its samples are no row count).
    """
    rows_in = sum(data_rows(text, header=not xy) for text in files.values())
    whole_files = quarantine.loc[quarantine["row"].isna(), "recording"]
    quarantined = int(quarantine["row"].notna().sum()) + sum(
        data_rows(files[r], header=not xy) for r in whole_files
    )
    dropped = sum(report["dropped_tracks"].values())
    kept = report["rows_kept"] if xy else len(tracks)
    assert rows_in == kept + quarantined + dropped
    assert (report["rows_in"], report["rows_kept"]) == (rows_in, kept)
    assert (report["rows_quarantined"], report["rows_in_dropped_tracks"]) == (quarantined, dropped)


@pytest.fixture(scope="module")
def scenario(sind_root) -> list[str]:
    return (sind_root / SCENARIO).read_text().splitlines()


def edit(lines: list[str], line: int, column: str, value: str) -> list[str]:
    """A copy of ``lines`` with one field of 1-based ``line`` replaced."""
    out = list(lines)
    fields = out[line - 1].split(",")
    fields[out[0].split(",").index(column)] = value
    out[line - 1] = ",".join(fields)
    return out


@pytest.mark.parametrize("case", ["header-only", "all-cars"])
def test_recording_without_pedestrians_is_reported_not_a_crash(scenario, case):
    empty = (
        [scenario[0]]
        if case == "header-only"
        else [line.replace(",pedestrian,", ",car,") for line in scenario[:40]]
    )
    files = {"A/empty": "\n".join(empty) + "\n", "A/good": "\n".join(scenario)}
    tracks, quarantine, report = ingest(files)
    assert report["recordings_without_pedestrians"] == ["A/empty"]
    assert report["recordings"]["A/empty"]["rows_kept"] == 0
    assert len(tracks) == 1666 and set(tracks["recording"]) == {"A/good"}
    assert len(quarantine) == (0 if case == "header-only" else 39)
    assert_rows_balance(files, tracks, quarantine, report)


def test_row_with_an_extra_field_is_quarantined_alone(scenario):
    lines = list(scenario)
    lines[100] += ",extra"  # line 101
    files = {"A/r": "\n".join(lines)}
    tracks, quarantine, report = ingest(files)
    assert quarantine[["row", "reason"]].values.tolist() == [
        [101, "11 fields, expected 10 as the header"]
    ]
    assert len(tracks) == 1665
    assert_rows_balance(files, tracks, quarantine, report)


def test_line_numbers_count_blank_lines(scenario):
    lines = scenario[:150] + ["", "   "] + scenario[150:]
    lines = edit(lines, 201, "x", "abc")
    files = {"A/r": "\n".join(lines) + "\n\n"}
    tracks, quarantine, report = ingest(files)
    assert quarantine[["row", "reason"]].values.tolist() == [[201, "non-numeric x"]]
    assert_rows_balance(files, tracks, quarantine, report)


def test_fractional_frame_and_empty_track_id_are_quarantined(scenario):
    frame = float(scenario[9].split(",")[1])
    lines = edit(edit(scenario, 10, "frame_id", f"{frame - 0.5}"), 20, "track_id", "")
    files = {"A/r": "\n".join(lines)}
    tracks, quarantine, report = ingest(files)
    assert quarantine[["row", "reason"]].values.tolist() == [
        [20, "empty track id"],
        [10, f"fractional frame_id {frame - 0.5:g}"],
    ]
    assert set(tracks["track_id"]) == {"A/r/P33", "A/r/P33~1", "A/r/P33~2"}  # split at the holes
    assert not tracks["frame"].duplicated().any()
    assert_rows_balance(files, tracks, quarantine, report)


@pytest.mark.parametrize(
    ("column", "value", "reason"),
    [
        ("x", "1e300", "|x| or |y| above ingest.max_abs_position=1e+07 m"),
        ("y", "-2e7", "|x| or |y| above ingest.max_abs_position=1e+07 m"),
        ("vx", "300", "speed above ingest.max_speed=12.5 m/s"),
        ("ay", "-50", "acceleration above ingest.max_acceleration=10 m/s²"),
    ],
)
def test_implausible_values_are_quarantined(scenario, column, value, reason):
    files = {"A/r": "\n".join(edit(scenario, 30, column, value))}
    tracks, quarantine, report = ingest(files)
    assert quarantine[["row", "reason"]].values.tolist() == [[30, reason]]
    assert np.isfinite(tracks[["x", "y"]].to_numpy()).all() and tracks["x"].abs().max() < 100
    assert_rows_balance(files, tracks, quarantine, report)


def test_plausibility_defaults_keep_every_row_of_the_sind_sample(sind_root):
    files = {
        p.parent.relative_to(sind_root).as_posix(): p.read_text()
        for p in sorted(sind_root.rglob("Ped_smoothed_tracks.csv"))
    }
    tracks, quarantine, report = ingest(files)
    assert quarantine.empty
    assert len(tracks) == sum(data_rows(t) for t in files.values()) == report["rows_kept"]
    settings = IngestSettings()
    assert np.hypot(tracks["vx"], tracks["vy"]).max() < settings.max_speed
    assert np.hypot(tracks["ax"], tracks["ay"]).max() < settings.max_acceleration


@pytest.mark.parametrize("value", [0, -5, "abc", True, float("nan"), float("inf"), None])
def test_frame_rate_must_be_a_positive_number(value):
    with pytest.raises(SettingsError, match=r"^frame_rate=.* must be a positive number"):
        IngestSettings(frame_rate=value)


def test_other_ingest_settings_are_checked_by_name():
    with pytest.raises(SettingsError, match="ingest.max_speed=0 must be a positive number"):
        IngestSettings(max_speed=0)
    with pytest.raises(SettingsError, match="ingest.savgol_order=7 must be ≥ 0 and below"):
        IngestSettings(savgol_order=7)
    with pytest.raises(SettingsError, match="unknown parameter.*ingest.max_sped"):
        IngestSettings.from_params(
            raw_format="sind", frame_rate=10, dt=DT, strict=False, ingest={"max_sped": 3}
        )


def test_sind_frame_rate_must_agree_with_the_timestamps(scenario):
    files = {"A/r": "\n".join(scenario)}
    ingest(files, frame_rate=10)  # the timestamps give 9.99 frames/s
    with pytest.raises(SettingsError, match=r"A/r/Ped_smoothed_tracks.csv: frame_rate=25 .* 9\.99"):
        ingest(files, frame_rate=25)


def as_xy(lines: list[str]) -> str:
    """A SinD file rewritten as an xy file (frame, id, x, y), 10 frames per second."""
    header = lines[0].split(",")
    f, i, x, y = (header.index(c) for c in ("frame_id", "track_id", "x", "y"))
    return "\n".join(
        " ".join(row[c] for c in (f, i, x, y)) for row in (r.split(",") for r in lines[1:])
    )


def test_xy_frame_rate_implying_impossible_speeds_is_an_error(scenario):
    files = {"walk": as_xy(scenario)}
    tracks, _, _ = ingest(files, raw_format="xy", frame_rate=10)
    assert np.hypot(tracks["vx"], tracks["vy"]).median() < 2
    with pytest.raises(SettingsError, match="walk: frame_rate=1000 makes a tenth of its steps"):
        ingest(files, raw_format="xy", frame_rate=1000)


def test_xy_spike_is_quarantined_and_a_jump_splits_the_track():
    rows = [f"{f} 1 {0.13 * f:.3f} 0" for f in range(40)]
    rows[10] = "10 1 500 0"  # a spike: reached and left at ~5 km/s
    rows[30:] = [f"{f} 1 {100 + 0.13 * f:.3f} 0" for f in range(30, 40)]  # a jump of 96 m
    files = {"walk": "\n".join(rows)}
    tracks, quarantine, report = ingest(files, raw_format="xy", frame_rate=10)
    assert quarantine[["row", "reason"]].values.tolist() == [
        [11, "moves faster than ingest.max_speed=12.5 m/s"]
    ]
    # Split at the hole the spike leaves (frames 9 → 11) and at the jump.
    assert sorted(tracks["track_id"].unique()) == ["walk/1", "walk/1~1", "walk/1~2"]
    assert report["recordings"]["walk"]["gap_splits"] == 2
    assert np.hypot(tracks["vx"], tracks["vy"]).max() < 2
    assert_rows_balance(files, tracks, quarantine, report, xy=True)


def test_xy_track_too_short_to_resample_is_listed():
    # Agent 2's one row lies between two grid points (t = 0.15 s): no sample; it is listed.
    files = {"walk": "\n".join([f"{f},1,{0.1 * f},0" for f in range(20)] + ["1.5,2,0,0"])}
    files["walk"] = files["walk"].replace("1.5,2", "3,2")
    tracks, quarantine, report = ingest(files, raw_format="xy", frame_rate=20)
    assert report["dropped_tracks"] == {"walk/2": 1}
    assert report["recordings"]["walk"]["dropped_tracks"] == ["walk/2"]
    assert set(tracks["track_id"]) == {"walk/1"}
    assert_rows_balance(files, tracks, quarantine, report, xy=True)


def test_quoted_fields_are_read_and_a_broken_quote_spoils_its_line_only():
    lines = sind_text(walk("P1", range(6))).splitlines()
    lines[1:] = [line.replace("P1,", '"P1",', 1) for line in lines[1:]]
    lines[3] = lines[3].replace('"P1",', '"P1,', 1)  # line 4: the quote never closes
    files = {"A/r": "\n".join(lines)}
    tracks, quarantine, report = ingest(files)
    assert quarantine[["row", "reason"]].values.tolist() == [
        [4, "1 fields, expected 10 as the header"]
    ]
    assert set(tracks["track_id"]) == {"A/r/P1", "A/r/P1~1"}
    assert_rows_balance(files, tracks, quarantine, report)
