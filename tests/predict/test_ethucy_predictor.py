"""The predictor's observed window follows the run (``chunking.chunk_length`` rows at its dt): an
ETH/UCY run's 8 rows at 0.4 s, a SinD run's (or an older folder's) 50 rows at 10 Hz. Synthetic
pedestrians and lines in ETH/UCY's raw format (no ETH/UCY file ships with the project)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ETHUCY_FILES

from ped_pipeline.predict import PredictInputError, QuerySettings, from_raw, from_samples
from ped_pipeline.predict.frame import frame_pedestrians
from ped_pipeline.predict.observed import (
    check_sample_times,
    detect_format,
    read_track_file,
    window_of,
)
from ped_pipeline.trajectories import DT, IngestSettings

# An ETH/UCY run's query settings, as conf/ethucy gives them: 8 rows, dt 0.4 s, a 3-row slope.
ETHUCY = QuerySettings(dt=0.4, causal_window=3, observed_rows=8)
VELOCITY = np.array([1.1, -0.4])  # m/s


def _walk(rows: int, dt: float = 0.4) -> pd.DataFrame:
    """A pedestrian walking at VELOCITY from (2, 3), ``rows`` samples ``dt`` apart."""
    t = np.arange(rows) * dt
    xy = np.array([2.0, 3.0]) + t[:, None] * VELOCITY
    return pd.DataFrame(
        {"t": t, "x": xy[:, 0], "y": xy[:, 1], "vx": 0.0, "vy": 0.0, "ax": 0.0, "ay": 0.0}
    )


def test_the_window_is_the_runs_and_fifty_rows_at_10_hz_without_one() -> None:
    assert window_of(ETHUCY) == (8, 0.4)
    assert window_of(None) == (50, DT)
    # Plain ingest options (a caller that names no window): SinD's 50 rows, at their dt.
    assert window_of(IngestSettings(dt=0.4)) == (50, 0.4)


def test_the_query_settings_come_from_the_folders_parameters() -> None:
    ethucy = QuerySettings.of_run(
        {"ingest": {"kinematics": "causal", "causal_window": 3}, "chunking": {"chunk_length": 8}},
        0.4,
    )
    assert (ethucy.observed_rows, ethucy.dt, ethucy.causal_window) == (8, 0.4, 3)
    # A folder written before the window (and the kinematics) were recorded: 50 rows, dataset.
    older = QuerySettings.of_run({"reachability": {}}, DT)
    assert (older.observed_rows, older.dt, older.kinematics) == (50, DT, "dataset")
    with pytest.raises(PredictInputError, match="observed window 1 rows"):
        QuerySettings(observed_rows=1)


def test_samples_fill_the_runs_window_and_keep_its_last_rows() -> None:
    walk = _walk(11)
    observed = from_samples(walk, "p", settings=ETHUCY)
    assert observed.past.shape == (8, 6)
    np.testing.assert_array_equal(observed.past[:, :2], walk[["x", "y"]].to_numpy()[-8:])
    # vx, vy from the positions (the 3-row causal slope of a straight walk: its velocity).
    np.testing.assert_allclose(observed.past[:, 2:4], np.tile(VELOCITY, (8, 1)), atol=1e-12)
    np.testing.assert_allclose(observed.past[:, 4:], 0.0, atol=1e-9)
    with pytest.raises(
        PredictInputError, match=r"need >= 8 samples, got 7 \(the last 2.8 s at 2.5 Hz"
    ):
        from_samples(_walk(7), "p", settings=ETHUCY)
    # The SinD window needs 50 rows, at 10 Hz.
    with pytest.raises(PredictInputError, match="need >= 50 samples, got 11"):
        from_samples(_walk(11, DT), "p")


def test_sample_times_are_checked_against_the_runs_dt() -> None:
    check_sample_times(np.arange(8) * 0.4, "p", ETHUCY)
    with pytest.raises(PredictInputError, match=r"expected dt=0.4 s \(2.5 Hz\)"):
        check_sample_times(np.arange(8) * DT, "p", ETHUCY)


def test_raw_positions_are_resampled_to_the_runs_grid() -> None:
    # 25 positions 0.13 s apart (3.12 s): 8 samples on the 0.4 s grid, the first at t = 0.
    t = np.arange(25) * 0.13
    xy = np.array([2.0, 3.0]) + t[:, None] * VELOCITY
    observed = from_raw(xy[:, 0], xy[:, 1], t, "p", settings=ETHUCY)
    assert observed.past.shape == (8, 6)
    grid = np.arange(8) * 0.4
    np.testing.assert_allclose(
        observed.past[:, :2], np.array([2.0, 3.0]) + grid[:, None] * VELOCITY, atol=1e-9
    )
    with pytest.raises(PredictInputError, match=r"need >= 8 samples, got 7 at 2.5 Hz"):
        from_raw(xy[:-4, 0], xy[:-4, 1], t[:-4], "p", settings=ETHUCY)  # 2.6 s: 7 samples


def test_an_ethucy_file_is_read_with_the_runs_window(tmp_path: Path) -> None:
    # Two pedestrians in the raw format (frame ped x y, a row every 10 frames at 25 fps):
    # pedestrian 1 has 10 rows, pedestrian 2 only 6 (too short for the 8-row window).
    lines = []
    for row in range(10):
        x, y = np.array([2.0, 3.0]) + VELOCITY * 0.4 * row
        lines.append(f"{10 * row}\t1.0\t{x:.6f}\t{y:.6f}")
        if row < 6:
            lines.append(f"{10 * row}\t2.0\t{5 + 0.3 * row:.6f}\t1.000000")
    path = tmp_path / "students009.txt"
    path.write_text("\n".join(lines) + "\n")
    # Headerless, it reads as xy unless named; both give the same grid at frame_rate 25.
    assert detect_format(lines[0]) == "xy"
    [observed] = read_track_file(path, raw_format="ethucy", frame_rate=25.0, settings=ETHUCY)
    assert observed.pedestrian == "1" and observed.past.shape == (8, 6)
    expected = np.array([2.0, 3.0]) + (np.arange(2, 10) * 0.4)[:, None] * VELOCITY
    np.testing.assert_allclose(observed.past[:, :2], expected, atol=1e-6)
    with pytest.raises(PredictInputError, match="need >= 8 samples, got 6"):
        read_track_file(path, raw_format="ethucy", track_id="2", frame_rate=25.0, settings=ETHUCY)
    [as_xy] = read_track_file(path, frame_rate=25.0, settings=ETHUCY)
    np.testing.assert_allclose(as_xy.past, observed.past, atol=1e-6)


def test_a_frame_counts_a_full_past_by_the_runs_window() -> None:
    full, short = _walk(8).assign(pedestrian="a"), _walk(7).assign(pedestrian="b")
    raw = _walk(8)[["t", "x", "y"]].assign(pedestrian="c")
    samples = frame_pedestrians(pd.concat([full, short]), settings=ETHUCY)
    assert [(p.observed.pedestrian, p.complete, len(p.observed.past)) for p in samples] == [
        ("a", True, 8),
        ("b", False, 7),
    ]
    [positions] = frame_pedestrians(raw, settings=ETHUCY)
    assert positions.complete and positions.observed.past.shape == (8, 6)
    # The same 8 rows are a short past for a SinD run's 50-row window.
    [sind] = frame_pedestrians(_walk(8, DT).assign(pedestrian="a"))
    assert not sind.complete


# ----------------------------------------------------------------- an ETH/UCY run's predictor


def ethucy_lines(file_index: int, pedestrians: int = 24, rows: int = 40) -> str:
    """One synthetic file in ETH/UCY's raw format (``frame ped x y``, a row every 10 frames):
    pedestrians walking at 0.6 or 1.4 m/s along one of four headings, turning slowly, with 2 cm
    of position noise (seeded per file)."""
    rng = np.random.default_rng(file_index)
    lines = []
    for ped in range(1, pedestrians + 1):
        speed = (0.6, 1.4)[ped % 2]
        heading = np.pi / 2 * (ped % 4) + 0.3 * rng.standard_normal()
        turn = 0.02 * rng.standard_normal()  # rad per row
        angle = heading + turn * np.arange(rows)
        steps = speed * 0.4 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        xy = (
            rng.uniform(0, 10, 2) + np.cumsum(steps, axis=0) + 0.02 * rng.standard_normal((rows, 2))
        )
        start = 10 * int(rng.integers(0, 200))
        lines += [f"{start + 10 * row}\t{ped}.0\t{x:.4f}\t{y:.4f}" for row, (x, y) in enumerate(xy)]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def ethucy_run(new_project, run_kedro, tmp_path_factory):
    """``kedro run --env=ethucy`` (through the predictor, a tiny encoder, 1 epoch) on 8
    synthetic files in a fresh project copy."""
    from conftest import TINY_TRAIN

    raw = tmp_path_factory.mktemp("ethucy_raw")
    for n, name in enumerate(ETHUCY_FILES):
        (raw / f"{name}.txt").write_text(ethucy_lines(n))
    project = new_project("ethucy_predictor")
    params = (
        f"raw_dir={raw},{TINY_TRAIN},train.max_epochs=1,reachability.n_jobs=1,"
        "calibration.resamples=20"
    )
    run_kedro(
        project,
        "run",
        "--env=ethucy",
        "--pipelines=data_processing,train,embed,cluster,reachability,predictor",
        f"--params={params}",
    )
    return project / "data" / "ethucy" / "07_model_output" / "predictor", raw


@pytest.mark.integration
def test_an_ethucy_runs_predictor_answers_from_8_rows_at_0_4_s(ethucy_run, tmp_path) -> None:
    import json
    import subprocess
    import sys

    from ped_pipeline.predict import Predictor

    folder, raw = ethucy_run
    settings = json.loads((folder / "settings.json").read_text())["parameters"]
    assert settings["chunking"]["chunk_length"] == 8
    predictor = Predictor.from_folder(folder)
    assert window_of(predictor.ingest) == (8, 0.4)
    assert (predictor.ingest.causal_window, predictor.steps) == (3, 12)

    walk = _walk(8).assign(pedestrian="w")
    [answer] = predictor.predict(walk, intersection="zara1", methods="physics")
    assert [s.step for s in answer.sets] == list(range(1, 13))
    np.testing.assert_allclose([s.t for s in answer.sets], 0.4 * np.arange(1, 13))
    # The box starts at p0 + v0·t: the walk's last position moved at its velocity.
    np.testing.assert_allclose(
        answer.sets[-1].zonotope.center,
        walk[["x", "y"]].to_numpy()[-1] + 4.8 * VELOCITY,
        atol=1e-6,
    )
    with pytest.raises(PredictInputError, match="need >= 8 samples, got 7"):
        predictor.predict(_walk(7), intersection="zara1")

    frame = pd.concat([walk, _walk(5).assign(pedestrian="s")])
    answers = predictor.predict_frame(frame, intersection="zara1", methods="physics")
    flags = {a.pedestrian: a.frame_flag for a in answers}
    assert flags["w"] is None and flags["s"] is not None  # 5 rows: a short past

    out = tmp_path / "sets.geojson"
    done = subprocess.run(
        [sys.executable, "-m", "ped_pipeline", "predict", "--model", str(folder),
         "--tracks", str(raw / "crowds_zara01.txt"), "--format", "ethucy", "--frame-rate", "25",
         "--track-id", "3", "--intersection", "zara1", "--method", "physics", "--out", str(out)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    features = json.loads(out.read_text())["features"]
    assert len(features) == 12 and {f["properties"]["pedestrian"] for f in features} == {"3"}
