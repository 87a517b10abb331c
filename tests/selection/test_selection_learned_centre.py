"""The ``learned_centre`` method in the engine: the physics box moved onto the forecast, fitted on
history tracks only, never on a scored track's future."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.forecast import fit_forecast
from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.instances import build_instances, instance_arrays
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.trajectories import DT, chunk_tracks

ROWS = 170  # three full chunks: two instances and two history windows per track
SPLITS = ["train"] * 8 + ["validation"] * 2 + ["test"] * 2


def _tracks() -> pd.DataFrame:
    """12 walkers on arcs (each its own speed, turn rate and heading) at one intersection."""
    rng = np.random.default_rng(0)
    t = np.arange(ROWS) * DT
    parts = []
    for i in range(len(SPLITS)):
        speed, turn, start = rng.uniform(0.8, 1.5), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)
        angle = start + turn * t
        vx, vy = speed * np.cos(angle), speed * np.sin(angle)
        parts.append(
            pd.DataFrame(
                {
                    "intersection": "A",
                    "recording": "A/r",
                    "track_id": f"A/r/P{i}",
                    "frame": np.arange(ROWS),
                    "t": t,
                    "x": np.cumsum(vx) * DT + 3.0 * i,
                    "y": np.cumsum(vy) * DT,
                    "vx": vx,
                    "vy": vy,
                    "ax": 0.0,
                    "ay": 0.0,
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


SPLIT = pd.DataFrame({"track_id": [f"A/r/P{i}" for i in range(len(SPLITS))], "split": SPLITS})


def _run(tracks: pd.DataFrame, *, calibration: bool) -> pd.DataFrame:
    chunks, _ = chunk_tracks(tracks)
    settings = SelectionSettings(methods=("learned_centre", "physics"), n_jobs=1, progress=False)
    return run_methods(
        build_instances(tracks),
        chunks,
        SPLIT,
        None,
        settings=settings,
        options=ReachabilityOptions(),
        methods=methods(),
        keep_sets=True,
        calibration=calibration,
    )


def _centres(rows: pd.DataFrame, method: str) -> pd.DataFrame:
    """instance_id → (48, 2) centres of R_1 … R_48 of ``method``."""
    of = rows[rows["method"] == method]
    return pd.Series(
        [np.stack([z.center for z in sets[1:]]) for sets in of["sets"]], index=of["instance_id"]
    )


def test_the_sets_are_the_physics_box_moved_onto_an_independently_fitted_forecast():
    tracks = _tracks()
    rows = _run(tracks, calibration=True)
    # The forecast fitted here from the train tracks' instances (observed rows, the 48 after).
    train = build_instances(tracks, SPLIT["track_id"][SPLIT["split"] == "train"])
    _, _, train_future = instance_arrays(train)
    by_track = {k: g.sort_values("frame") for k, g in tracks.groupby("track_id")}
    train_past = np.stack(
        [
            by_track[r.track_id][["x", "y"]].to_numpy()[
                50 * r.chunk_index : 50 * r.chunk_index + 50
            ]
            for r in train.itertuples()
        ]
    )
    forecast = fit_forecast(train_past, train_future)
    scored = build_instances(tracks, SPLIT["track_id"][SPLIT["split"] != "train"])
    past = np.stack(
        [
            by_track[r.track_id][["x", "y"]].to_numpy()[
                50 * r.chunk_index : 50 * r.chunk_index + 50
            ]
            for r in scored.itertuples()
        ]
    )
    p0, _, truth = instance_arrays(scored)
    expected = p0[:, None, :] + forecast.predict(past)
    learned = _centres(rows, "learned_centre").loc[scored["instance_id"]]
    assert np.allclose(np.stack(learned.to_numpy()), expected, atol=1e-9)
    # same generators as the physics box, so the same area at every step
    of = rows.set_index(["instance_id", "method"])
    for instance in scored["instance_id"]:
        box, moved = (
            of.loc[(instance, "physics"), "sets"],
            of.loc[(instance, "learned_centre"), "sets"],
        )
        assert all(
            np.array_equal(a.generators, b.generators) for a, b in zip(box, moved, strict=True)
        )
    # the row's centre errors are those centres' distances to the truth
    error = np.stack(
        of.xs("learned_centre", level="method").loc[scored["instance_id"], "centre_error_per_step"]
    )
    assert np.allclose(error, np.linalg.norm(expected - truth, axis=-1))


@pytest.mark.parametrize("calibration", [True, False])
def test_moving_the_scored_tracks_futures_changes_no_forecast(calibration):
    """Every row after the first instance's p₀ of the validation and test tracks moved 7 m: the
    first instances' learned centres stay (no sample after p₀, no scored track in the fit). The
    plain evaluation fits on train + validation tracks (its history), so there only the test
    tracks move."""
    tracks = _tracks()
    moved = tracks.copy()
    scored = ["validation", "test"] if calibration else ["test"]
    ids = SPLIT["track_id"][SPLIT["split"].isin(scored)]
    after = moved["track_id"].isin(ids) & (moved["frame"] > 49)
    moved.loc[after, "x"] += 7.0
    before = _centres(_run(tracks, calibration=calibration), "learned_centre")
    after_move = _centres(_run(moved, calibration=calibration), "learned_centre")
    first = [i for i in before.index if i.endswith("#0")]
    assert len(first) == len(ids)
    for instance in first:
        assert np.array_equal(before[instance], after_move[instance])
    # the moved rows are p₀ of the later instances, whose centres move with them
    later = [i for i in before.index if i.endswith("#1")]
    assert all(np.allclose(after_move[i] - before[i], [7.0, 0.0]) for i in later)


def test_the_method_is_known_to_the_settings_and_needs_no_method_table_entry():
    settings = SelectionSettings(methods=("baseline", "learned_centre", "physics"))
    assert settings.selectors == ("baseline",)
    with pytest.raises(ValueError, match="unknown methods"):
        SelectionSettings(methods=("learned_center",))
