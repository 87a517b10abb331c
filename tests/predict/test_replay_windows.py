"""The replay's per-tick windows, cut at once from a recording, against the definition: at tick k,
each pedestrian with a sample at k and its samples of the same gap-free run up to k, the last 50."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.predict.observed import OBSERVED, PredictInputError
from ped_pipeline.predict.replay import _span, _Timeline
from ped_pipeline.trajectories import DT, FEATURES


def recording() -> pd.DataFrame:
    """Three tracks: A ticks 0–79, B ticks 30–119 with ticks 60–64 missing, C ticks 100–109."""
    ticks = {"A": np.arange(0, 80), "B": np.r_[30:60, 65:120], "C": np.arange(100, 110)}
    rows = []
    for name, grid in ticks.items():
        values = np.random.default_rng(len(name) + ord(name)).normal(size=(len(grid), 6))
        table = pd.DataFrame(values, columns=list(FEATURES))
        table.insert(0, "t", grid * DT)
        table.insert(0, "track_id", f"Demo/rec/{name}")
        rows.append(table)
    return pd.concat(rows).sample(frac=1.0, random_state=0)  # any row order


def expected(tracks: pd.DataFrame, tick: int) -> dict[str, np.ndarray]:
    out = {}
    for track, unsorted in tracks.groupby("track_id"):
        rows = unsorted.sort_values("t")
        grid = np.rint(rows["t"].to_numpy() / DT).astype(int)
        if tick not in grid:
            continue
        start = int(np.flatnonzero(grid == tick)[0])
        while start > 0 and grid[start - 1] == grid[start] - 1:  # back along the gap-free run
            start -= 1
        end = int(np.flatnonzero(grid == tick)[0]) + 1
        values = rows[["t", *FEATURES]].to_numpy()[start:end]
        out[track.rsplit("/", 1)[-1]] = values[-OBSERVED:]
    return out


def test_windows_per_tick_match_the_definition() -> None:
    tracks = recording()
    timeline = _Timeline.of(tracks)
    frames = timeline.frames(0, 119)
    assert len(frames) == 120
    for tick in (0, 49, 59, 60, 64, 65, 79, 80, 105, 114, 119):
        frame, want = frames[tick], expected(tracks, tick)
        got = {p: rows[["t", *FEATURES]].to_numpy() for p, rows in frame.groupby("pedestrian")}
        assert got.keys() == want.keys(), tick
        for name in want:
            np.testing.assert_array_equal(got[name], want[name])
    # B's window never spans its gap: 50 samples again only 50 ticks after it
    assert len(frames[113].query("pedestrian == 'B'")) == OBSERVED - 1
    assert len(frames[114].query("pedestrian == 'B'")) == OBSERVED
    assert timeline.first_window_s() == pytest.approx(49 * DT)


def test_a_span_outside_the_recording_is_refused_with_its_extent() -> None:
    timeline = _Timeline.of(recording())
    assert _span(timeline, None, None, 3.0) == (49, 78)  # 3 s after the first full window: 30 ticks
    assert _span(timeline, 10.0, 500.0, 3.0) == (100, 119)  # clipped to the recording
    with pytest.raises(PredictInputError, match=r"holds no tick of the recording \(0.0…11.9 s\)"):
        _span(timeline, 500.0, None, 3.0)
