"""Context of every chunk at its t₀: the light join, the map, motion, unknowns and causality."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.trajectories.context import (
    UNKNOWN,
    ContextMap,
    ContextSettings,
    crosswalk_signal,
    join_context,
    light_times,
    live_context,
    recording_signals,
    signal_state_name,
)

DT = 0.1001


def light_table() -> pd.DataFrame:
    """Rows are changes of either light; timestamp(ms) and RawFrameID disagree by 30 s."""
    t = np.array([10.0, 20.0, 25.0, 30.0, 40.0])
    return pd.DataFrame(
        {
            "RawFrameID": np.round((t + 30.0) / DT * 3).astype(int),
            "timestamp(ms)": t * 1000,
            "A": [0, 1, 1, 3, 0],
            "B": [0, 1, 1, 3, 1],
            "Other": [0, 0, 1, 1, 1],  # a change of another light: rows 2 and 4 repeat A, B
            "Broken": [0, 1, np.nan, 2, 1],  # no code, and a code SinD does not have
        }
    )


def test_forward_fill_age_and_disagreement():
    table = light_table()
    signal = crosswalk_signal(table, ("A", "B"), light_times(table, "timestamp", DT, "t"), "t")
    t0 = np.array([5.0, 10.0, 15.0, 20.0, 22.0, 27.0, 31.0, 45.0])
    state, age = signal.at(t0)
    # Before the first row unknown; held since the first row: red, age unknown; green from
    # 20 s (the repeat at 25 s is no change); yellow from 30 s; A and B disagree from 40 s.
    assert list(state) == [UNKNOWN, "red", "red", "green", "green", "green", "yellow", UNKNOWN]
    np.testing.assert_allclose(age, [np.nan, np.nan, np.nan, 0.0, 2.0, 7.0, 1.0, np.nan])
    broken = crosswalk_signal(table, ("Broken",), light_times(table, "timestamp", DT, "t"), "t")
    assert list(broken.at(np.array([12.0, 22.0, 27.0, 32.0, 41.0]))[0]) == [
        "red",
        "green",
        UNKNOWN,
        UNKNOWN,
        "green",
    ]


def test_time_key_timestamp_and_raw_frame():
    table = light_table()
    np.testing.assert_allclose(light_times(table, "timestamp", DT, "t"), [10, 20, 25, 30, 40])
    # RawFrameID / 3 frames of dt: the 30 s this table's RawFrameID is ahead (to one raw frame).
    raw = light_times(table, "raw_frame", DT, "t")
    np.testing.assert_allclose(raw, [40, 50, 55, 60, 70], atol=DT / 3)
    signal = crosswalk_signal(table, ("A",), raw, "t")
    assert signal.at(np.array([22.0, 52.0]))[0].tolist() == [UNKNOWN, "green"]


def test_missing_light_column_names_file_and_columns():
    table = light_table()
    with pytest.raises(ValueError, match=r"lights\.csv: no light column\(s\) \['C'\]"):
        crosswalk_signal(table, ("A", "C"), light_times(table, "timestamp", DT, "x"), "lights.csv")


def box(x0, y0, x1, y1) -> dict:
    return {"type": "Polygon", "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]}


def crosswalk_map(*extra: dict) -> ContextMap:
    """A north crosswalk x ∈ [−2, 2], y ∈ [10, 30] (axis along y, 20 m); road around it; a
    sidewalk north of the road (y ∈ [30, 40]); ``extra`` features."""
    features = [
        *extra,
        {
            "type": "Feature",
            "properties": {"region": "crosswalk", "arm": "N"},
            "geometry": box(-2, 10, 2, 30),
        },
        {"type": "Feature", "properties": {"region": "road"}, "geometry": box(-50, -30, 50, 30)},
        {"type": "Feature", "properties": {"region": "sidewalk"}, "geometry": box(-50, 30, 50, 40)},
    ]
    return ContextMap.from_geojson({"type": "FeatureCollection", "features": features})


def test_region_arm_and_distance_to_far_end():
    points = np.array(
        [
            [0, 15],  # on the crosswalk walking north: far end y = 30
            [0, 15],  # on it walking south: far end y = 10
            [0, 12],  # standing on it: the farther end, y = 30
            [0, 33],  # standing on the sidewalk 3 m from it: faces it, far end y = 10
            [0, 33],  # walking away from it (north): faces none
            [30, 35],  # standing on the sidewalk, 28 m away: faces none
            [30, 0],  # on the road, 28 m away
            [0, 60],  # outside every region
        ],
        dtype=float,
    )
    velocity = np.array([[0, 1], [0, -1], [0, 0], [0, 0], [0, 1], [0, 0], [1, 0], [0, 0]], float)
    walking = np.hypot(*velocity.T) >= 0.3
    region, arm, remaining = crosswalk_map().locate(points, velocity, walking, 5.0)
    assert list(region) == [
        "crosswalk",
        "crosswalk",
        "crosswalk",
        "sidewalk",
        "sidewalk",
        "sidewalk",
        "road",
        UNKNOWN,
    ]
    assert list(arm) == ["N", "N", "N", "N", UNKNOWN, UNKNOWN, UNKNOWN, UNKNOWN]
    np.testing.assert_allclose(remaining, [15, 5, 18, 23, np.nan, np.nan, np.nan, np.nan])


def test_a_walker_where_crosswalks_overlap_is_on_the_one_along_its_heading():
    east = {
        "type": "Feature",
        "properties": {"region": "crosswalk", "arm": "E"},
        "geometry": box(-2, 10, 20, 14),  # axis along x, 22 m, overlapping the north one
    }
    points = np.array([[0.0, 12.0]] * 3)
    velocity = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    walking = np.array([True, True, False])
    _, arm, remaining = crosswalk_map(east).locate(points, velocity, walking, 5.0)
    # North: to y = 30; east: to x = 20; standing in both: the first arm (E), its farther end.
    assert list(arm) == ["N", "E", "E"]
    np.testing.assert_allclose(remaining, [18.0, 20.0, 20.0])


def test_a_map_without_crosswalks_gives_regions_and_no_arm():
    features = [
        {"type": "Feature", "properties": {"region": "road"}, "geometry": box(-50, -30, 50, 30)},
        {"type": "Feature", "properties": {"region": "sidewalk"}, "geometry": box(-50, 30, 50, 40)},
    ]
    bare = ContextMap.from_geojson({"type": "FeatureCollection", "features": features})
    points = np.array([[0.0, 35.0], [0.0, 0.0], [0.0, 60.0]])
    region, arm, remaining = bare.locate(points, np.ones((3, 2)), np.ones(3, dtype=bool), 5.0)
    assert list(region) == ["sidewalk", "road", UNKNOWN]
    assert list(arm) == [UNKNOWN] * 3 and np.isnan(remaining).all()


def chunk_table(speeds: np.ndarray, start: tuple[float, float], t_start: float) -> pd.DataFrame:
    """One track walking north from ``start`` at ``speeds`` (one per sample), chunks of 10 rows."""
    n = len(speeds)
    t = t_start + DT * np.arange(n)
    y = start[1] + np.concatenate([[0.0], np.cumsum(speeds[1:] * DT)])
    return pd.DataFrame(
        {
            "chunk_id": [f"X/r/P1#{i // 10}" for i in range(n)],
            "intersection": "X",
            "recording": "X/r",
            "track_id": "X/r/P1",
            "chunk_index": np.arange(n) // 10,
            "step": np.arange(n) % 10,
            "frame": np.arange(n),
            "t": t,
            "x": start[0],
            "y": y,
            "vx": 0.0,
            "vy": speeds,
            "ax": 0.0,
            "ay": 0.0,
            "is_padding": False,
        }
    )


def signals_of(table: pd.DataFrame) -> dict:
    return {
        "X/r": {"N": crosswalk_signal(table, ("A",), light_times(table, "timestamp", DT, "t"), "t")}
    }


def test_join_motion_time_standing_and_signal():
    # Walk for 1 s, stand 2.5 s, walk again: chunks end at rows 9, 19, 29, 39.
    speeds = np.r_[np.full(10, 1.0), np.zeros(25), np.full(5, 1.0)]
    chunks = chunk_table(speeds, (0.0, 11.0), 18.5)
    table, report = join_context(
        chunks, {"X": crosswalk_map()}, signals_of(light_table()), ContextSettings()
    )
    t0 = 18.5 + DT * np.array([9, 19, 29, 39])
    np.testing.assert_allclose(table["t0"], t0)
    assert list(table["motion"]) == ["walking", "standing", "standing", "walking"]
    # Standing since the last moving sample, row 9.
    np.testing.assert_allclose(table["time_standing_s"], [0, 10 * DT, 20 * DT, 0])
    expected = ["red", "green", "green", "green"]  # A turns green at 20 s; t0 = 19.4 … 22.4 s
    assert list(table["signal_state"]) == expected
    np.testing.assert_allclose(table["signal_age_s"], [np.nan, *(t0[1:] - 20.0)])
    assert report["signal_state"] == {"green": 3, "red": 1}
    assert report["motion"] == {"standing": 2, "walking": 2}


def test_unknown_context_is_kept_and_counted():
    chunks = chunk_table(np.full(30, 1.0), (0.0, 11.0), 1.0)  # t0 before the lights' first row
    other = chunks.assign(
        chunk_id=lambda d: d["chunk_id"].str.replace("X/r", "Y/q"),
        intersection="Y",
        recording="Y/q",
        track_id="Y/q/P1",
    )
    both = pd.concat([chunks, other], ignore_index=True)
    table, report = join_context(
        both, {"X": crosswalk_map()}, signals_of(light_table()), ContextSettings()
    )
    assert len(table) == 6 and table["chunk_id"].is_unique
    assert (table["signal_state"] == UNKNOWN).all()
    assert list(table.loc[table["intersection"] == "Y", "region"]) == [UNKNOWN] * 3
    assert report["signal_unknown_by_reason"] == {
        "no map or regions for the intersection": 3,
        "t0 before the light table's first row": 3,
    }


def test_context_uses_nothing_after_t0():
    rng = np.random.default_rng(5)
    speeds = np.abs(rng.normal(0.6, 0.5, 60))
    chunks = chunk_table(speeds, (0.0, 9.0), 15.0)
    lights = light_table()
    maps = {"X": crosswalk_map()}
    before, _ = join_context(chunks, maps, signals_of(lights), ContextSettings())
    for _, row in before.iterrows():
        later = chunks["t"] > row["t0"]
        changed = chunks.copy()
        changed.loc[later, ["x", "y", "vx", "vy"]] = rng.normal(0, 20, (int(later.sum()), 4))
        future = lights.copy()
        after_t0 = future["timestamp(ms)"] / 1000 > row["t0"]
        future.loc[after_t0, "A"] = 3 - future.loc[after_t0, "A"]
        # A new change just after t₀ too.
        future = pd.concat(
            [
                future,
                pd.DataFrame(
                    {
                        "timestamp(ms)": [row["t0"] * 1000 + 1],
                        "A": [1],
                        "B": [0],
                        "Other": [0],
                        "RawFrameID": [0],
                    }
                ),
            ]
        ).sort_values("timestamp(ms)", kind="stable")
        after, _ = join_context(changed, maps, signals_of(future), ContextSettings())
        pd.testing.assert_series_equal(
            after.set_index("chunk_id").loc[row["chunk_id"]],
            row.rename(row["chunk_id"]).drop("chunk_id"),
        )


def test_recording_lights_and_light_file_lookup(tmp_path):
    (tmp_path / "X" / "r").mkdir(parents=True)
    (tmp_path / "X" / "held").mkdir(parents=True)
    (tmp_path / "X" / "empty").mkdir(parents=True)
    light_table().to_csv(tmp_path / "X" / "r" / "TrafficLight_r.csv", index=False)
    settings = ContextSettings(
        recording_lights={"X/r/TrafficLight_r.csv": ["X/held"]}, signals={"X": {"N": ("A", "B")}}
    )
    signals, sources = recording_signals(
        {"X/r": "X", "X/held": "X", "X/empty": "X"}, tmp_path, settings, DT
    )
    assert sorted(signals) == ["X/held", "X/r"]
    assert sources["X/empty"] == "no light file"
    assert sources["X/held"].startswith("X/r/TrafficLight_r.csv (context.recording_lights")
    with pytest.raises(ValueError, match="context.recording_lights"):
        recording_signals(
            {"X/r": "X"}, tmp_path, ContextSettings(recording_lights={"nope.csv": ["X/*"]}), DT
        )


def test_settings_name_the_bad_key():
    with pytest.raises(ValueError, match="context.standing_speed"):
        ContextSettings(standing_speed=0)
    with pytest.raises(ValueError, match=r"context.signals.X: arms \['Q'\]"):
        ContextSettings(signals={"X": {"Q": ("A",)}})


def test_live_context_of_a_window_is_the_joined_context_of_its_chunk():
    # Walk 1 s, stand 2.5 s: the window of rows 0 … 29 is the track so far (join_context's chunk
    # ending at row 29); a window that stands throughout counts from its first sample (29 rows
    # back: a lower bound, as the join's from a track's first sample).
    speeds = np.r_[np.full(10, 1.0), np.zeros(25), np.full(5, 1.0)]
    chunks = chunk_table(speeds, (0.0, 11.0), 18.5)
    joined, _ = join_context(chunks, {"X": crosswalk_map()}, {}, ContextSettings())
    rows = chunks[["x", "y", "vx", "vy", "ax", "ay"]].to_numpy()
    standing = np.r_[np.repeat(rows[15:16], 15, axis=0), rows[15:30]]  # 30 rows, all standing
    past = np.stack([rows[:30], standing])
    live = live_context(
        past,
        np.array(["X", "X"], dtype=object),
        np.array(["green", UNKNOWN], dtype=object),
        np.array([4.0, np.nan]),
        maps={"X": crosswalk_map()},
        settings=ContextSettings(),
        dt=DT,
    )
    at = joined.iloc[2]  # the chunk ending at row 29
    for column in ("region", "crosswalk_arm", "motion"):
        assert live[column][0] == at[column]
    assert live["crosswalk_remaining_m"][0] == pytest.approx(at["crosswalk_remaining_m"])
    np.testing.assert_allclose(live["time_standing_s"], [20 * DT, 29 * DT])
    assert list(live["signal_state"]) == ["green", UNKNOWN]
    np.testing.assert_allclose(live["signal_age_s"], [4.0, np.nan])


@pytest.mark.parametrize(
    ("given", "name"),
    [("GREEN", "green"), (" red", "red"), (1, "green"), ("0", "red"), (3.0, "yellow"),
     (None, UNKNOWN), (np.nan, UNKNOWN), ("unknown", UNKNOWN)],
)  # fmt: skip
def test_live_signal_states_by_name_or_sind_code(given, name):
    assert signal_state_name(given) == name


@pytest.mark.parametrize("given", ["blue", 2, "walk"])
def test_an_unknown_signal_state_is_refused_with_the_choices(given):
    with pytest.raises(ValueError, match="expected one of red, green, yellow, unknown"):
        signal_state_name(given)
