"""``ped-pipeline replay`` and the ``replay`` pipeline on a small run of the SinD sample in a fresh
project (``sind_run``, conftest.py): the latency table, its summary, the plotly figure (JSON, HTML)
and the GIF of a short span, consistent with each other."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from kedro_datasets.plotly import JSONDataset
from PIL import Image

from ped_pipeline.predict.observed import OBSERVED
from ped_pipeline.predict.replay import FILES, SHOWN_TIMES
from ped_pipeline.trajectories import DT

# a kedro run (the sind_run fixture, conftest.py, shared by the files of the group), the CLI
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("sind_run")]

SIND_FILE = Path("Changchun/changchun_pudong_507_009/Ped_smoothed_tracks.csv")
SPAN = (10.0, 13.0)  # s: 3 s of the recording, two pedestrians walking


def expected_sets(tracks: pd.DataFrame, ticks: np.ndarray) -> np.ndarray:
    """Per tick, the pedestrians with a full window of past samples at that tick."""
    grid = np.rint(tracks["t"].to_numpy() / DT).astype(int)
    tracks = tracks.assign(grid=grid).sort_values(["track_id", "grid"])
    tracks["past"] = tracks.groupby("track_id").cumcount()
    return np.array(
        [int((tracks.loc[tracks["grid"] == k, "past"] >= OBSERVED - 1).sum()) for k in ticks]
    )


def test_replay_writes_a_consistent_table_figure_html_and_gif(
    sind_run, sind_root: Path, tmp_path: Path
) -> None:
    out = tmp_path / "replay"
    folder = sind_run.folder
    result = subprocess.run(
        [sys.executable, "-m", "ped_pipeline", "replay", "--model", str(folder)]
        + ["--tracks", str(sind_root / SIND_FILE), "--from", str(SPAN[0]), "--to", str(SPAN[1])]
        + ["--method", "transformer_clusters", "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "ticks" in result.stdout and str(out) in result.stdout

    latency = pd.read_csv(out / FILES["latency"])
    span = SPAN[1] - SPAN[0]
    assert abs(len(latency) - span * 10) <= 1
    assert np.allclose(np.diff(latency["t"]), DT)
    assert (latency["wall_ms"] > 0).all() and (latency["cpu_ms"] >= 0).all()
    # every pedestrian with a full window at a tick has its sets, the others are counted
    from ped_pipeline.predict.replay import read_recording

    recording = read_recording(sind_root / SIND_FILE)
    full = expected_sets(recording, latency["tick"].to_numpy())
    assert (latency["predicted"].to_numpy() == full).all() and full.sum() > 0
    assert (latency["predicted"] + latency["short_past"] == latency["pedestrians"]).all()

    summary = json.loads((out / FILES["summary"]).read_text())
    assert summary["ticks"] == len(latency)
    assert summary["methods"] == ["transformer_clusters"]
    assert summary["over_budget"] == int((latency["wall_ms"] > summary["budget_ms"]).sum())
    busy = latency.loc[latency["pedestrians"] > 0, "wall_ms"]
    assert summary["wall_ms_max"] == pytest.approx(busy.max(), abs=0.01)
    assert summary["wall_ms_p50"] <= summary["wall_ms_p95"] <= summary["wall_ms_max"]
    assert summary["deadline_fallbacks"] == 0 and summary["intersection"] == "Changchun"

    # the plotly figure, read back as kedro-viz reads it: one slider step and frame per tick
    figure = JSONDataset(filepath=str(out / FILES["figure"])).load()
    assert len(figure.frames) == len(latency) == len(figure.layout.sliders[0].steps)
    for frame, n in zip(figure.frames, full, strict=True):
        by_name = {trace.name: trace for trace in frame.data}
        for shown in SHOWN_TIMES:
            xs = by_name[f"set at {shown:g} s"].x
            assert sum(x is None for x in xs) == n  # one outline per pedestrian with a window
    regions = {trace.name for trace in figure.data} - {t.name for t in figure.frames[0].data}
    assert {"crosswalk", "sidewalk"} <= regions

    html = (out / FILES["html"]).read_text()
    assert "plotly" in html and len(html) > 1_000_000  # plotly.js inlined: standalone

    gif = Image.open(out / FILES["gif"])
    assert gif.format == "GIF" and gif.n_frames == len(latency)
    assert gif.info["duration"] == 100


def test_the_replay_pipeline_writes_its_datasets(sind_run, run_kedro) -> None:
    run_kedro(
        sind_run.project,
        "run",
        "--env=sind",
        "--pipelines=replay",
        "--params=replay.span_s=2.0",
    )
    folder = sind_run.project / "data/sind/08_reporting/replay"
    latency = pd.read_csv(folder / "replay_latency.csv")
    assert abs(len(latency) - 20) <= 1
    summary = json.loads((folder / "replay_summary.json").read_text())
    assert summary["ticks"] == len(latency) and summary["recording"]
    figure = JSONDataset(filepath=str(folder / "replay_figure.json")).load()
    assert len(figure.frames) == len(latency)
    assert Image.open(folder / "replay.gif").n_frames == len(latency)
    assert (folder / "replay.html").stat().st_size > 1_000_000
