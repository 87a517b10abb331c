"""A frame as one HTTP request to the served MLflow model (``frame: true`` / ``deadline_ms``),
beside today's request format, on a real small run of the SinD sample (``sind_run``)."""

from __future__ import annotations

import gc
import json
import urllib.error
import urllib.request

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.datasets.predictor import PredictorDataset
from ped_pipeline.predict import Predictor
from ped_pipeline.reachability import Zonotope

# a kedro run and mlflow models serve: the sind_run fixture and its server (conftest.py), shared
# by the files of the group
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("sind_run")]

FEATURES = ["x", "y", "vx", "vy", "ax", "ay"]


def _post(url: str, table: pd.DataFrame) -> tuple[int, str]:
    body = {"dataframe_split": table.to_dict(orient="split", index=False)}
    request = urllib.request.Request(
        url, json.dumps(body).encode(), {"Content-Type": "application/json"}
    )
    try:
        with urllib.request.urlopen(request, timeout=300) as response:
            return response.status, response.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, error.read().decode()


def test_a_frame_is_one_request_and_todays_requests_keep_working(
    sind_run, served_sind_model
) -> None:
    windows = [
        track.iloc[-60:].assign(pedestrian=str(name))
        for name, track in list(sind_run.tracks.sort_values("t").groupby("track_id"))[:4]
    ]
    frame = pd.concat(windows)[["pedestrian", "intersection", "t", *FEATURES]]
    short = windows[0].iloc[-8:].assign(pedestrian="short")[frame.columns]
    url = served_sind_model

    status, text = _post(url, pd.concat([frame, short]).assign(frame=True))
    assert status == 200, text
    answers = json.loads(text)["predictions"]
    assert [a["pedestrian"] for a in answers] == [*frame["pedestrian"].unique(), "short"]
    assert answers[-1]["frame_flag"] == "short_past"
    assert answers[-1]["status"] == "fallback_physics:short_past"
    assert all("frame_flag" not in a and len(a["sets"]) == 48 for a in answers[:-1])

    # today's format: one pedestrian's window, the same answer as in the frame
    one = windows[1].iloc[-50:][["pedestrian", "intersection", *FEATURES]]
    status, text = _post(url, one)
    assert status == 200, text
    [single] = json.loads(text)["predictions"]
    in_frame = answers[1]
    for key in ("pedestrian", "status", "clusters", "K", "T", "calibration"):
        assert single[key] == in_frame[key], key
    np.testing.assert_allclose(
        [s["area"] for s in single["sets"]], [s["area"] for s in in_frame["sets"]], rtol=1e-9
    )

    # the compact answer: the same sets (area, and the polygon rebuilt from its directions)
    status, text = _post(url, pd.concat([frame, short]).assign(frame=True, answer="compact"))
    assert status == 200, text
    compact = json.loads(text)["predictions"]
    for full_answer, small in zip(answers, compact, strict=True):
        for f, c in zip(full_answer["sets"], small["sets"], strict=True):
            assert "vertices" not in c and c["area"] == pytest.approx(f["area"], rel=1e-9)
            rebuilt = Zonotope(c["center"], np.reshape(c["generators"], (2, -1))).vertices()
            # the same corners (the walk may start at another one)
            np.testing.assert_allclose(np.sort(rebuilt, 0), np.sort(f["vertices"], 0), atol=1e-9)
    status, text = _post(url, frame.assign(frame=True, answer="short"))
    assert status == 400 and "answer='short'" in text

    status, text = _post(url, frame.assign(deadline_ms=0.0))
    assert status == 200, text
    assert {a["frame_flag"] for a in json.loads(text)["predictions"]} == {"deadline"}

    status, text = _post(url, frame.drop(columns="t").assign(frame=True))
    assert status == 400 and "missing columns t" in text


def test_loading_the_served_predictor_freezes_the_heap_it_leaves(sind_run) -> None:
    """The catalog's load (what the served model does once) leaves the process's heap frozen,
    so a full collection walks only the objects made after it (a frame's answers)."""
    gc.unfreeze()
    try:
        predictor = PredictorDataset(str(sind_run.folder)).load()
        assert isinstance(predictor, Predictor)
        frozen = gc.get_freeze_count()
        assert frozen > 10_000  # the predictor, torch, pandas …: all of the heap at load
        assert len(gc.get_objects()) < frozen  # what the collector still walks: what came after
    finally:
        gc.unfreeze()
