"""Only the past (ISSUE21 item 1): change every sample after t₀ of a SinD recording, and nothing
observed at t₀ changes — the tracks up to t₀, the observed chunk (the encoder's input and the raw
cluster features are functions of its rows), the instance's p₀ and v₀ — and the predictor's query
features from the samples up to t₀ are the chunk's own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.predict.observed import as_observed
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.trajectories import DT, FEATURES, IngestSettings, chunk_tracks, ingest_recordings

RECORDING = "Tianjin/scenarios/cross_illegal"  # one pedestrian, P18, 394 rows
RAW = Path(__file__).resolve().parents[2] / "data" / "sind" / "01_raw" / RECORDING
TRACK = f"{RECORDING}/P18"
CHUNK = 4  # rows 200–249 (docs/method.md §8); t₀ = its last row, 48 rows of truth follow
T0_ROW = 50 * CHUNK + 49


def future_changed(text: str, t0_frame: int) -> str:
    """The file with every row after ``t0_frame`` moved and its vx … ay changed (within the
    plausibility bounds); the lines up to t₀ kept byte for byte."""
    lines = text.splitlines()
    header = lines[0].split(",")
    col = {name: header.index(name) for name in ("frame_id", "x", "y", "vx", "vy", "ax", "ay")}
    out = [lines[0]]
    for line in lines[1:]:
        fields = line.split(",")
        k = int(fields[col["frame_id"]]) - t0_frame
        if k > 0:
            changed = {
                "x": float(fields[col["x"]]) + 2.0 * np.sin(0.3 * k),
                "y": float(fields[col["y"]]) - 1.5 * (1 - np.cos(0.2 * k)),
                "vx": -float(fields[col["vx"]]) + 0.5,
                "vy": 3.0,
                "ax": -2.0,
                "ay": 1.5,
            }
            for name, value in changed.items():
                fields[col[name]] = repr(float(value))
        out.append(",".join(fields))
    return "\n".join(out) + "\n"


def processed(text: str, settings: IngestSettings) -> tuple[pd.DataFrame, pd.DataFrame]:
    tracks, quarantine, _ = ingest_recordings({RECORDING: lambda: text}, settings)
    assert quarantine.empty
    chunks, _ = chunk_tracks(tracks, 50, 2)
    return tracks.sort_values("frame", ignore_index=True), chunks


@pytest.fixture(scope="module")
def original() -> str:
    return (RAW / "Ped_smoothed_tracks.csv").read_text()


def test_nothing_observed_at_t0_depends_on_a_later_sample(original):
    settings = IngestSettings()  # the default: kinematics causal
    tracks, chunks = processed(original, settings)
    t0_frame = int(tracks["frame"].iloc[T0_ROW])
    changed_tracks, changed_chunks = processed(future_changed(original, t0_frame), settings)

    past = tracks["frame"] <= t0_frame
    assert not tracks.loc[~past, ["x", "vx"]].equals(changed_tracks.loc[~past, ["x", "vx"]])
    pd.testing.assert_frame_equal(tracks[past], changed_tracks[past])  # every column, exactly
    observed = chunks[chunks["chunk_index"] <= CHUNK].reset_index(drop=True)
    changed_observed = changed_chunks[changed_chunks["chunk_index"] <= CHUNK].reset_index(drop=True)
    pd.testing.assert_frame_equal(observed, changed_observed)

    instance = build_instances(tracks).set_index("instance_id").loc[f"{TRACK}#{CHUNK}"]
    changed = build_instances(changed_tracks).set_index("instance_id").loc[f"{TRACK}#{CHUNK}"]
    for column in ("p0_x", "p0_y", "v0_x", "v0_y", "frame"):
        assert instance[column] == changed[column]
    assert not np.array_equal(instance["truth_x"], changed["truth_x"])  # the future did change


def test_the_query_derives_the_features_of_the_chunks(original):
    """The predictor's samples and raw ``x y t`` requests, given the rows up to t₀, give the
    observed chunk of the run's ingest (one function derives both)."""
    tracks, chunks = processed(original, IngestSettings())
    chunk = (
        chunks[chunks["chunk_id"] == f"{TRACK}#{CHUNK}"].sort_values("step")[list(FEATURES)]
    ).to_numpy()
    t0_frame = int(tracks["frame"].iloc[T0_ROW])
    file_rows = pd.read_csv(RAW / "Ped_smoothed_tracks.csv")
    file_rows = file_rows[file_rows["frame_id"] <= t0_frame]
    # SinD's own vx … ay are sent and not used: the query derives them as the ingest did.
    samples = file_rows[list(FEATURES)].assign(t=file_rows["timestamp_ms"] / 1000.0)
    np.testing.assert_array_equal(as_observed(samples)[0].past, chunk)
    # Raw positions on the pipeline's grid (SinD's clock steps 0.1001001 s, the grid dt 0.1001 s):
    # resampled, they are the chunk's positions, and the same function derives the rest.
    raw = file_rows[["x", "y"]].assign(t=file_rows["frame_id"] * DT)
    np.testing.assert_allclose(as_observed(raw)[0].past, chunk, rtol=0, atol=1e-9)
    assert as_observed(samples)[0].v0.tolist() == chunk[-1, 2:4].tolist()


@pytest.mark.parametrize(("kinematics", "sees_the_future"), [("causal", False), ("dataset", True)])
def test_the_xy_ingest_filter_sees_the_future_only_with_kinematics_dataset(
    original, kinematics, sees_the_future
):
    """The test above has teeth: the centred Savitzky–Golay filter of ``kinematics: dataset``
    (xy files) changes at t₀ when the future does."""
    rows = pd.read_csv(RAW / "Ped_smoothed_tracks.csv")
    t0_frame = int(rows["frame_id"].iloc[T0_ROW])

    def xy(table: pd.DataFrame) -> str:
        return "\n".join(
            f"{f} 18 {x!r} {y!r}" for f, x, y in table[["frame_id", "x", "y"]].itertuples(False)
        )

    later = rows["frame_id"] > t0_frame
    moved = rows.assign(x=rows["x"].where(~later, rows["x"] + 2.0))
    settings = IngestSettings(raw_format="xy", frame_rate=1 / 0.1001, kinematics=kinematics)

    def at_t0(text: str) -> np.ndarray:
        tracks, _, _ = ingest_recordings({"seq": lambda: text}, settings, suffix="")
        return tracks.loc[tracks["frame"] == t0_frame, ["vx", "vy", "ax", "ay"]].to_numpy()

    assert (not np.array_equal(at_t0(xy(rows)), at_t0(xy(moved)))) == sees_the_future
