"""ETH/UCY on synthetic lines in the raw format (no ETH/UCY file ships with the project): the reader,
its bad rows, the leave-one-scene-out folds of conf/ethucy, and the constant-velocity ADE / FDE."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import ETHUCY_FILES

from ped_pipeline.evaluation.displacement import (
    MEAN_OF_PLACES,
    constant_velocity,
    displacement_errors,
    displacement_table,
)
from ped_pipeline.selection.folds import plan_folds
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.trajectories import (
    IngestSettings,
    InputDataError,
    SettingsError,
    ingest_recordings,
    intersection_of,
)

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "conf" / "ethucy"
DATA = yaml.safe_load((CONF / "parameters_data_processing.yml").read_text())
REACHABILITY = yaml.safe_load((CONF / "parameters_reachability.yml").read_text())["reachability"]


def ingest(files: dict[str, str], **settings):
    """ETH/UCY files (name → text) read with the conf/ethucy settings (and ``settings``)."""
    values = {"raw_format": "ethucy", "frame_rate": 25.0, "dt": 0.4} | settings
    return ingest_recordings(
        {name: (lambda t=text: t) for name, text in files.items()},
        IngestSettings(**values),
        intersections=DATA["intersections"],
        suffix=".txt",
    )


# Pedestrian 1 walks 0.4 m per row along x, then turns to y; pedestrian 2 stands still twice and
# moves once. Tabs and spaces as the repository's files have them, ids written as floats.
GOOD = "\n".join(
    [
        "780\t1.0\t0.0\t5.0",
        "780\t2.0\t3.0\t3.0",
        "790\t1.0\t0.4\t5.0",
        "790\t2.0\t3.0\t3.0",
        "800 1.0 0.8 5.0",
        "800 2.0 3.2 3.0",
        "810\t1.0\t1.2\t5.0",
        "820\t1.0\t1.2\t5.6",
    ]
)


def test_rows_on_the_grid_with_causal_differences():
    # kinematics dataset: the reader's own differences (the causal default recomputes them from
    # the positions, as for every format: tests/trajectories/test_kinematics.py)
    tracks, quarantine, report = ingest({"biwi_eth": GOOD}, kinematics="dataset")
    assert quarantine.empty
    assert report["rows_in"] == report["rows_kept"] == 8
    one = tracks[tracks["track_id"] == "biwi_eth/1"]
    assert (one["intersection"] == "eth").all()
    np.testing.assert_allclose(one["t"], [31.2, 31.6, 32.0, 32.4, 32.8])  # frame / 25 = k·0.4
    assert one["frame"].tolist() == [780, 790, 800, 810, 820]
    # Backward differences (m/s): 0.4 m per 0.4 s; the first row repeats the first difference.
    np.testing.assert_allclose(one["vx"], [1.0, 1.0, 1.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(one["vy"], [0.0, 0.0, 0.0, 0.0, 1.5], atol=1e-9)
    # Acceleration: the backward difference of the velocity from the third row on.
    np.testing.assert_allclose(one["ax"], [0.0, 0.0, 0.0, 0.0, -2.5], atol=1e-9)
    np.testing.assert_allclose(one["ay"], [0.0, 0.0, 0.0, 0.0, 3.75], atol=1e-9)
    two = tracks[tracks["track_id"] == "biwi_eth/2"]
    np.testing.assert_allclose(two["vx"], [0.0, 0.0, 0.5], atol=1e-9)


def test_the_causal_default_derives_velocities_from_past_positions_only():
    tracks, _, _ = ingest({"biwi_eth": GOOD})
    one = tracks[tracks["track_id"] == "biwi_eth/1"]
    x = one["x"].to_numpy()
    # a straight walk of 0.4 m per 0.4 s up to row 3: the least-squares slope of rows ≤ t is 1 m/s
    np.testing.assert_allclose(one["vx"].to_numpy()[1:4], 1.0, atol=1e-9)
    assert one["vx"].iloc[0] == 0.0  # one row: no motion seen yet
    assert np.allclose(np.diff(x[:4]), 0.4)


def test_nothing_after_a_row_changes_its_values():
    changed = GOOD.replace("820\t1.0\t1.2\t5.6", "820\t1.0\t3.0\t1.0")
    before, _, _ = ingest({"biwi_eth": GOOD})
    after, _, _ = ingest({"biwi_eth": changed})
    columns = ["x", "y", "vx", "vy", "ax", "ay"]
    kept = before["frame"] < 820
    pd.testing.assert_frame_equal(before.loc[kept, columns], after.loc[kept, columns])


def test_bad_rows_are_quarantined_with_file_and_line():
    lines = GOOD.splitlines()
    lines[1] = "780\t2.0\t3.0"  # 3 fields
    lines[3] = "790\t2.0\tabc\t3.0"  # non-numeric x
    lines.insert(5, "800\t2.5\t3.0\t3.0")  # fractional ped id (line 6)
    lines.append("825\t1.0\t1.2\t5.6")  # between grid points (line 10)
    lines.append("820\t1.0\t9.0\t9.0")  # a second row of pedestrian 1 at frame 820 (line 11)
    tracks, quarantine, report = ingest({"crowds_zara01": "\n".join(lines)})
    reasons = dict(zip(quarantine["row"].tolist(), quarantine["reason"], strict=True))
    assert reasons == {
        2: "3 fields, expected 4 (frame ped x y)",
        4: "non-numeric x",
        6: "fractional ped id 2.5",
        10: "frame not on the grid k·dt (frame_rate=25, dt=0.4)",
        11: "duplicate (track, frame) row",
    }
    assert set(quarantine["file"]) == {"crowds_zara01.txt"}
    counts = report["recordings"]["crowds_zara01"]
    assert (counts["rows_in"], counts["rows_kept"], counts["rows_quarantined"]) == (11, 6, 5)
    assert counts["rows_in"] == counts["rows_kept"] + counts["rows_quarantined"]
    assert len(tracks) == 6


def test_strict_stops_naming_file_and_row():
    with pytest.raises(InputDataError, match=r"^students001.txt, row 2: 3 fields"):
        ingest({"students001": "0 1 0 0\n0 2 1\n"}, strict=True)


def test_a_missing_frame_splits_the_track():
    text = "\n".join(f"{f} 4 {0.05 * f:.2f} 1.0" for f in (0, 10, 20, 40, 50))
    tracks, _, report = ingest({"biwi_hotel": text})
    assert sorted(tracks["track_id"].unique()) == ["biwi_hotel/4", "biwi_hotel/4~1"]
    assert report["recordings"]["biwi_hotel"]["gap_splits"] == 1
    assert (tracks["intersection"] == "hotel").all()


@pytest.mark.parametrize(
    ("frame_rate", "message"),
    [(2.5, "10 grid steps apart"), (250.0, "between the grid points")],
)
def test_a_wrong_frame_rate_is_named(frame_rate, message):
    text = "\n".join(f"{f} 1 {0.05 * f:.2f} 1.0" for f in range(0, 100, 10))
    with pytest.raises(SettingsError, match=rf"biwi_eth.txt: frame_rate={frame_rate:g}.*{message}"):
        ingest({"biwi_eth": text}, frame_rate=frame_rate)


# ------------------------------------------------------------------ leave-one-scene-out


def test_each_scene_is_tested_once_and_the_training_only_files_never():
    rows = [
        {
            "intersection": intersection_of(f"all_data/{name}", DATA["intersections"]),
            "recording": f"all_data/{name}",
            "track_id": f"all_data/{name}/{p}",
            "split": "validation" if p == 0 else "train",
        }
        for name in ETHUCY_FILES
        for p in range(3)
    ]
    track_split = pd.DataFrame(rows)
    instances = track_split[["track_id"]].assign(instance_id=track_split["track_id"] + "#0")
    settings = SelectionSettings.from_params(REACHABILITY)
    evaluated, plan = plan_folds(instances, track_split, settings)
    scene_of = track_split.set_index("track_id")["intersection"]
    tested = {
        f: sorted(set(g["track_id"].str.split("/").str[1])) for f, g in evaluated.groupby("fold")
    }
    assert tested == {
        0: ["biwi_eth"],
        1: ["biwi_hotel"],
        2: ["students001", "students003"],
        3: ["crowds_zara01"],
        4: ["crowds_zara02"],
    }
    training_only = set(
        track_split["track_id"][
            track_split["recording"].str.endswith(("crowds_zara03", "uni_examples"))
        ]
    )
    assert len(training_only) == 6
    assert not training_only & set(evaluated["track_id"])
    for fold, (history, _) in plan.items():
        assert training_only <= history
        assert set(scene_of[list(history)]) == set(scene_of) - {settings.intersections[fold]}


# ------------------------------------------------------------------ ADE / FDE
def test_displacement_errors_by_hand():
    # Constant velocity 1 m/s along x from the origin, dt 0.5: forecast (0.5, 0), (1, 0), (1.5, 0).
    forecast = constant_velocity(np.zeros((2, 2)), np.array([[1.0, 0.0], [1.0, 0.0]]), 3, 0.5)
    np.testing.assert_allclose(forecast[0], [[0.5, 0.0], [1.0, 0.0], [1.5, 0.0]])
    truth = np.array(
        [
            [[0.5, 0.0], [1.0, 0.0], [1.5, 0.0]],  # exact: 0 / 0
            [[0.5, 3.0], [1.0, 4.0], [4.5, 4.0]],  # errors 3, 4, 5: ADE 4, FDE 5
        ]
    )
    ade, fde = displacement_errors(forecast, truth)
    np.testing.assert_allclose(ade, [0.0, 4.0])
    np.testing.assert_allclose(fde, [0.0, 5.0])
    table = displacement_table(
        np.array(["zara1", "eth", "eth"], dtype=object),
        np.array(["a/1", "b/1", "b/1~1"], dtype=object),
        np.array([1.0, 2.0, 4.0]),
        np.array([2.0, 3.0, 5.0]),
    )
    assert table["place"].tolist() == ["eth", "zara1", MEAN_OF_PLACES]
    assert table["instances"].tolist() == [2, 1, 3]
    assert table["tracks"].tolist() == [1, 1, 2]  # b/1 and its part b/1~1 are one pedestrian
    np.testing.assert_allclose(table["ade"], [3.0, 1.0, 2.0])  # the mean of places, unweighted
    np.testing.assert_allclose(table["fde"], [4.0, 2.0, 3.0])
