"""The predictor's input handling and GeoJSON output, without a model (real SinD files)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import predict_cli, predict_cli_in_process

from ped_pipeline.predict import (
    MethodPrediction,
    PredictInputError,
    StepSet,
    as_observed,
    from_raw,
    from_samples,
    read_track_file,
    sets_geojson,
)
from ped_pipeline.reachability import Zonotope
from ped_pipeline.trajectories import DT, IngestSettings
from ped_pipeline.trajectories.kinematics import causal_features

SIND_FILE = Path("Changchun/changchun_pudong_507_009/Ped_smoothed_tracks.csv")


def _walk(n: int = 60) -> pd.DataFrame:
    t = np.arange(n) * DT
    return pd.DataFrame(
        {"x": 1.2 * t, "y": 0.5 * t, "vx": 1.2, "vy": 0.5, "ax": 0.0, "ay": 0.0, "t": t}
    )


@pytest.mark.parametrize("kinematics", ["causal", "dataset"])
def test_samples_keep_the_last_50_rows(kinematics: str) -> None:
    walk = _walk(60)
    observed = from_samples(walk, "p1", "Tianjin", settings=IngestSettings(kinematics=kinematics))
    expected = walk[["x", "y", "vx", "vy", "ax", "ay"]].to_numpy()[-50:]
    if kinematics == "dataset":  # the columns as given
        np.testing.assert_array_equal(observed.past, expected)
    else:  # derived from x, y over all 60 rows: the walk's exact velocity
        np.testing.assert_allclose(observed.past, expected, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(observed.p0, expected[-1, :2])
    assert (observed.pedestrian, observed.intersection) == ("p1", "Tianjin")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: from_samples(np.zeros((5, 6))), "need >= 50 samples, got 5"),
        (lambda: from_samples(_walk().drop(columns=["vx", "ay"])), "missing columns vx, ay"),
        (lambda: from_samples(_walk().assign(x=np.nan)), "NaN/inf value(s), first in column x"),
        (lambda: from_samples(_walk().assign(vy=np.inf)), "NaN/inf value(s), first in column vy"),
        (
            lambda: from_samples(_walk().assign(t=np.r_[0.0, 0.0, np.arange(2, 60) * DT])),
            "time does not increase at sample 1",
        ),
        (lambda: from_samples(_walk().assign(t=np.arange(60) * 0.5)), "expected dt=0.1001 s"),
        (
            lambda: from_raw([0, 1, 2, 3, 4], [0] * 5, [0, 0.1, 0.2, 0.3, 0.4]),
            "need >= 50 samples, got 4 at 10 Hz",
        ),
        (lambda: from_raw([0, 1], [0, 1, 2], [0, 1]), "differ in length"),
        (
            lambda: from_raw(np.arange(60.0), np.zeros(60), np.arange(60.0)[::-1]),
            "does not increase",
        ),
    ],
)
def test_bad_inputs_name_the_problem(make, message: str) -> None:
    with pytest.raises(PredictInputError, match=None) as caught:
        make()
    assert message in caught.value.message


def test_raw_positions_are_resampled_and_differentiated_by_the_ingest() -> None:
    # 25 Hz samples of a walk at constant velocity (1.3, -0.4) m/s: on the 10 Hz grid the ingest's
    # causal velocities are exactly that velocity and the accelerations zero.
    t = 3.0 + np.arange(200) * 0.04
    observed = from_raw(1.3 * t, -0.4 * t, t, "r")
    grid = np.arange(np.ceil(t[0] / DT), np.floor(t[-1] / DT) + 1) * DT
    np.testing.assert_allclose(observed.past[:, 0], 1.3 * grid[-50:], atol=1e-9)
    np.testing.assert_allclose(observed.past[:, 2:4], [[1.3, -0.4]] * 50, atol=1e-9)
    np.testing.assert_allclose(observed.past[:, 4:], 0.0, atol=1e-6)


def test_a_batch_table_gives_one_observed_per_pedestrian() -> None:
    table = pd.concat([_walk().assign(pedestrian="a"), _walk(55).assign(pedestrian="b")])
    batch = as_observed(table)
    assert [o.pedestrian for o in batch] == ["a", "b"]
    assert all(o.past.shape == (50, 6) for o in batch)
    stacked = as_observed(np.stack([o.past for o in batch]))
    np.testing.assert_array_equal(stacked[1].past[:, :2], batch[1].past[:, :2])
    # 50 rows only: the first has no earlier position (v = 0, docs/data.md "Kinematics")
    assert (stacked[1].past[0, 2:] == 0).all()
    np.testing.assert_allclose(stacked[1].past[1:], batch[1].past[1:], rtol=0, atol=1e-9)


def test_a_sind_file_gives_every_track_with_50_samples(sind_root: Path) -> None:
    path = sind_root / SIND_FILE
    raw = pd.read_csv(path)
    observed = read_track_file(path)
    counts = raw.groupby("track_id").size()
    # Each track has ≥ 50 rows and no frame gap, or it appears in parts (docs/data.md).
    assert 0 < len(observed) <= int((counts >= 50).sum())
    one = read_track_file(path, track_id=observed[0].pedestrian)
    assert len(one) == 1
    rows = raw[raw["track_id"] == observed[0].pedestrian].sort_values("frame_id")
    xy = rows[["x", "y"]].to_numpy()
    causal = causal_features(xy, np.arange(len(rows)), DT, IngestSettings().causal_window)
    np.testing.assert_allclose(one[0].past, np.hstack([xy, causal])[-50:])
    as_published = read_track_file(
        path, track_id=observed[0].pedestrian, settings=IngestSettings(kinematics="dataset")
    )
    np.testing.assert_allclose(
        as_published[0].past, rows[["x", "y", "vx", "vy", "ax", "ay"]].to_numpy()[-50:]
    )
    with pytest.raises(PredictInputError, match="no track 'nope'"):
        read_track_file(path, track_id="nope")


def test_geojson_polygons_follow_the_zonotope_vertices() -> None:
    box = Zonotope([1.0, 2.0], [[1.0, 0.0], [0.0, 0.5]])
    segment = Zonotope([0.0, 0.0], [[1.0], [0.0]])
    prediction = MethodPrediction(
        "p",
        "X",
        "physics",
        "ok",
        None,
        (),
        None,
        0,
        0,
        None,
        "uncalibrated",
        (StepSet(1, DT, box), StepSet(2, 2 * DT, segment)),
    )
    collection = json.loads(json.dumps(sets_geojson([prediction])))
    first, second = collection["features"]
    ring = first["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1]
    assert sorted(map(tuple, ring[:-1])) == [(0.0, 1.5), (0.0, 2.5), (2.0, 1.5), (2.0, 2.5)]
    assert first["properties"] == {
        "pedestrian": "p",
        "method": "physics",
        "step": 1,
        "t": DT,
        "level": None,
        "area": 2.0,
        "status": "ok",
        "calibration": "uncalibrated",
        "fold": None,
        "new_intersection": False,
    }
    assert second["geometry"]["type"] == "LineString"


@pytest.mark.integration
def test_cli_help_and_one_line_errors(tmp_path: Path) -> None:
    """The last error through the console script's own process; the others through the same
    click command in this process (conftest.predict_cli_in_process)."""
    shown = predict_cli_in_process("--help")
    assert shown.returncode == 0 and "--track-id" in shown.stdout
    short = tmp_path / "Ped_smoothed_tracks.csv"  # SinD format: 5 samples of one pedestrian
    short.write_text(
        "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,ax,ay\n"
        + "\n".join(f"P1,{i},{100.1 * i},pedestrian,{0.1 * i},0,1,0,0,0" for i in range(5))
    )
    # The file must exist before a model is loaded; its window is the run's (the model's).
    missing = predict_cli_in_process(
        "--model", str(tmp_path), "--tracks", str(tmp_path / "none.csv"), "--out", "o.json"
    )
    assert missing.returncode == 1 and "none.csv: no such file" in missing.stderr
    assert predict_cli_in_process("--tracks", str(short)).returncode == 2
    failed = predict_cli(
        "--model", str(tmp_path), "--tracks", str(short), "--out", str(tmp_path / "o.json")
    )
    assert failed.returncode == 1
    assert failed.stderr.strip().splitlines()[-1].startswith("Error: ")
    assert str(tmp_path) in failed.stderr.strip().splitlines()[-1]  # not a predictor folder
