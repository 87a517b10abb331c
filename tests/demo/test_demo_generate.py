"""The generated demo: determinism, behaviours, kinematics, geometry, lights and ground truth."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import shapely

from ped_pipeline.demo import (
    BEHAVIOURS,
    DT,
    ORACLE_LABELS,
    PHASE_TO_ORACLE,
    PHASES,
    DemoConfig,
    allocate,
    chunk_ground_truth,
    generate_demo,
    region_shapes,
)
from ped_pipeline.demo.lights import GREEN, RED

SMALL = {"seed": 7, "n_pedestrians": 64, "n_recordings": 2, "recording_duration_s": 400.0}
MIN_PER_BEHAVIOUR = 5
CROSSERS = ("cross_green", "wait_then_cross", "cross_red")


@pytest.fixture(scope="module")
def demo():
    return generate_demo(DemoConfig.from_params(SMALL))


@pytest.fixture(scope="module")
def shapes(demo):
    return region_shapes(demo.regions)


def _files(data) -> dict[str, bytes]:
    """What the pipeline writes, as bytes: recordings, light tables and regions."""
    out = {
        f"{r}/tracks": part.to_csv(index=False).encode()
        for r, part in data.tracks.groupby("recording")
    }
    out |= {
        f"{r}/lights": table.to_csv(index=False).encode()
        for r, table in data.traffic_lights.items()
    }
    out["regions"] = json.dumps(data.regions, indent=2).encode()
    return out


def _light_state(demo, recording: str, arm: str, frames: np.ndarray) -> np.ndarray:
    table = demo.traffic_lights[recording]
    changes = table["RawFrameID"].to_numpy() // 3
    column = table[f"Pedestrian Traffic light {arm}"].to_numpy()
    return column[np.searchsorted(changes, frames, side="right") - 1]


def test_same_seed_gives_identical_files_and_another_seed_does_not(demo):
    again = generate_demo(DemoConfig.from_params(SMALL))
    pd.testing.assert_frame_equal(demo.tracks, again.tracks)
    assert _files(demo) == _files(again)
    other = generate_demo(DemoConfig.from_params({**SMALL, "seed": 8}))
    assert _files(other)["Demo/demo_001/tracks"] != _files(demo)["Demo/demo_001/tracks"]


def test_tracks_have_sind_timing_and_unique_ids(demo):
    tracks = demo.tracks
    assert set(tracks["recording"]) == {"Demo/demo_001", "Demo/demo_002"}
    assert (tracks["track_id"] == tracks["recording"] + "/" + tracks["raw_id"]).all()
    assert np.allclose(tracks["timestamp_ms"], tracks["frame"] * 100.1001)
    step = tracks.groupby("track_id")["frame"].diff().dropna()
    assert (step == 1).all()  # no frame gaps: data_processing chunks each track from its first row
    assert tracks.groupby("recording")["raw_id"].nunique().sum() == SMALL["n_pedestrians"]
    assert tracks[["x", "y", "vx", "vy", "ax", "ay"]].notna().all().all()


def test_at_least_n_tracks_of_every_behaviour_each_showing_its_phases(demo):
    per_track = demo.tracks.groupby("track_id")
    behaviour = per_track["behaviour"].first()
    counts = behaviour.value_counts()
    assert (
        counts.reindex(list(BEHAVIOURS)).to_numpy().tolist()
        == allocate(64, DemoConfig().behaviour_mix).tolist()
    )
    assert (counts.reindex(list(BEHAVIOURS)) >= MIN_PER_BEHAVIOUR).all()
    phases = per_track["phase"].agg(set)
    seconds_waiting = per_track["phase"].agg(lambda p: (p == "waiting").sum() * DT)
    for track_id, b in behaviour.items():
        seen = phases[track_id]
        if b in CROSSERS:
            assert "crossing_crosswalk" in seen and seen <= {
                "walking_sidewalk",
                "crossing_crosswalk",
                "waiting",
            }
        if b == "wait_then_cross":
            assert seconds_waiting[track_id] >= 2.0
        if b in ("cross_green", "cross_red"):
            assert "waiting" not in seen
        if b == "cross_diagonal":
            assert seen == {"walking_sidewalk", "crossing_outside"}
        if b == "walk_sidewalk":
            assert seen == {"walking_sidewalk"}
        if b == "stand":
            assert seen == {"standing"}


def test_walking_speeds_average_about_1_3_with_per_person_spread(demo):
    tracks = demo.tracks
    speed = np.hypot(tracks["vx"], tracks["vy"])
    walking = tracks["phase"].isin(["walking_sidewalk", "crossing_crosswalk", "crossing_outside"])
    per_track = speed[walking].groupby(tracks.loc[walking, "track_id"]).mean()
    assert 1.1 <= per_track.mean() <= 1.5
    assert per_track.std() >= 0.08
    assert per_track.min() >= 0.7 and per_track.max() <= 2.1
    # Standing and waiting people barely move, yet never have velocities that are all exactly 0.
    still = tracks["phase"].isin(["standing", "waiting"])
    assert speed[still].median() < 0.15
    assert tracks.groupby("track_id")[["vx", "vy"]].agg(lambda v: (v != 0).any()).all().all()


def test_velocities_and_accelerations_agree_with_positions(demo):
    tracks = demo.tracks
    grouped = tracks.groupby("track_id")
    dx = grouped["x"].shift(-1) - tracks["x"] - DT * tracks["vx"]
    dy = grouped["y"].shift(-1) - tracks["y"] - DT * tracks["vy"]
    residual = np.hypot(dx, dy).dropna()
    assert residual.quantile(0.99) < 0.04 and residual.max() < 0.1  # metres
    dvx = grouped["vx"].shift(-1) - tracks["vx"] - DT * tracks["ax"]
    assert np.abs(dvx.dropna()).quantile(0.99) < 0.1  # m/s
    acceleration = np.hypot(tracks["ax"], tracks["ay"])
    assert acceleration.quantile(0.99) < 2.5


def test_crosswalk_crossings_stay_inside_their_crosswalk(demo, shapes):
    tracks = demo.tracks
    crossing = tracks["phase"] == "crossing_crosswalk"
    assert crossing.any()
    for arm, part in tracks[crossing].groupby("arm"):
        inside = shapely.contains_xy(shapes[f"crosswalk:{arm}"].buffer(0.1), part["x"], part["y"])
        assert inside.all(), arm
    # Crosswalk users never set foot on the road, the junction or the stop-line strip.
    users = tracks[tracks["behaviour"].isin(CROSSERS)]
    legal = shapely.union_all([shapes["sidewalk"], shapes["crosswalk"]]).buffer(0.1)
    assert shapely.contains_xy(legal, users["x"], users["y"]).all()
    walkers = tracks[tracks["behaviour"].isin(["walk_sidewalk", "stand"])]
    assert shapely.contains_xy(shapes["sidewalk"].buffer(0.1), walkers["x"], walkers["y"]).all()


def test_diagonal_crossers_cross_the_junction_outside_the_crosswalks(demo, shapes):
    tracks = demo.tracks
    diagonal = tracks[tracks["phase"] == "crossing_outside"]
    on_junction = shapely.contains_xy(shapes["intersection"], diagonal["x"], diagonal["y"])
    assert on_junction.groupby(diagonal["track_id"]).mean().min() > 0.5
    assert not shapely.contains_xy(
        shapes["sidewalk"].buffer(-0.2), diagonal["x"], diagonal["y"]
    ).any()


def test_every_arm_is_crossed_in_both_directions(demo):
    tracks = demo.tracks
    crossing = tracks[
        (tracks["phase"] == "crossing_crosswalk")
        & tracks["behaviour"].isin(["cross_green", "wait_then_cross"])
    ]
    ends = crossing.groupby("track_id").agg(
        arm=("arm", "first"),
        x0=("x", "first"),
        x1=("x", "last"),
        y0=("y", "first"),
        y1=("y", "last"),
    )
    dx, dy = ends["x1"] - ends["x0"], ends["y1"] - ends["y0"]
    across = np.where(ends["arm"].isin(["N", "S"]), dx, dy)  # N/S crosswalks are walked east–west
    assert (np.abs(across) > 14.0).all()  # all the way over the 16 m road
    seen = set(zip(ends["arm"], np.sign(across).astype(int), strict=True))
    assert seen == {(arm, sign) for arm in "NESW" for sign in (-1, 1)}


def test_the_lights_decide_who_waits_and_who_crosses(demo):
    tracks = demo.tracks
    users = tracks[tracks["behaviour"].isin(CROSSERS)]
    for track_id, track in users.groupby("track_id"):
        recording, arm, b = (
            track["recording"].iloc[0],
            track["arm"].iloc[0],
            track["behaviour"].iloc[0],
        )
        onto = track.loc[track["phase"] == "crossing_crosswalk", "frame"].iloc[0]
        state = _light_state(demo, recording, arm, np.array([onto]))[0]
        if b == "cross_red":
            assert state == RED, track_id
        else:
            assert state == GREEN, track_id
        if b == "wait_then_cross":
            arrived = track.loc[track["phase"] == "waiting", "frame"].iloc[0]
            assert _light_state(demo, recording, arm, np.array([arrived]))[0] == RED, track_id


def test_chunk_ground_truth_majority_ties_short_chunks_and_mapping():
    phase = ["walking_sidewalk"] * 3 + ["waiting"] * 2 + ["crossing_crosswalk"] * 2 + ["standing"]
    frames = pd.DataFrame(
        {
            "track_id": ["D/r/P1"] * 8 + ["D/r/P2"] * 3,
            "frame": [*range(10, 18), 5, 6, 7],
            "phase": phase + ["crossing_outside"] * 3,
            "behaviour": ["wait_then_cross"] * 8 + ["cross_diagonal"] * 3,
        }
    )
    chunks = chunk_ground_truth(
        frames.sample(frac=1.0, random_state=0), chunk_length=4, min_chunk_length=2
    )
    assert chunks["chunk_id"].tolist() == ["D/r/P1#0", "D/r/P1#1", "D/r/P2#0"]
    # Chunk 1 = waiting, crossing, crossing, standing: crossing has the majority.
    assert chunks["phase"].tolist() == [
        "walking_sidewalk",
        "crossing_crosswalk",
        "crossing_outside",
    ]
    assert chunks["phase_share"].tolist() == [0.75, 0.5, 1.0]
    assert chunks["oracle_label"].tolist() == ["not_cross", "cross_now", "cross_illegal"]
    tie = chunk_ground_truth(frames.iloc[2:6], chunk_length=4)  # 1 walking, 2 waiting, 1 crossing
    assert tie["phase"].tolist() == ["waiting"]
    tie = chunk_ground_truth(
        frames.iloc[3:7], chunk_length=4
    )  # 2 waiting, 2 crossing: PHASES order
    assert tie["phase"].tolist() == ["waiting"]
    dropped = chunk_ground_truth(frames.iloc[:5], chunk_length=4, min_chunk_length=2)
    assert dropped["chunk_id"].tolist() == ["D/r/P1#0"]  # a last chunk of 1 row is dropped


def test_phase_mapping_covers_every_phase_with_oracle_labels():
    assert set(PHASE_TO_ORACLE) == set(PHASES)
    assert set(PHASE_TO_ORACLE.values()) <= set(ORACLE_LABELS)
    assert len(ORACLE_LABELS) == 7


def test_default_size_is_about_1650_chunks():
    tracks = generate_demo(DemoConfig()).tracks
    rows = tracks.groupby("track_id").size()
    chunks = int((rows // 50 + (rows % 50 >= 2)).sum())
    assert 1500 <= chunks <= 2000


def test_config_rejects_unknown_or_bad_parameters():
    with pytest.raises(ValueError, match="unknown parameter"):
        DemoConfig.from_params({"n_pedestrian": 3})
    with pytest.raises(ValueError, match=r"unknown parameter demo\.walking\.speed"):
        DemoConfig.from_params({"walking": {"speed": 1.0}})
    with pytest.raises(ValueError, match="behaviour_mix"):
        DemoConfig.from_params({"behaviour_mix": {"jaywalk": 1.0}})
    with pytest.raises(ValueError, match="too short"):
        DemoConfig.from_params({"recording_duration_s": 100.0})
