"""History bank (matched / continuation), rotation helper, folds without leakage, fallback chain."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from test_selection_instances import sind_sample

from ped_pipeline.errors import UserError
from ped_pipeline.reachability import ReachabilityOptions, reachable_sets
from ped_pipeline.selection.engine import plan_folds
from ped_pipeline.selection.fallback import Selection, run_chain
from ped_pipeline.selection.history import HistoryBank, heading, rotate_about_start
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.trajectories import chunk_tracks


def _tracks(lengths):
    parts = []
    for j, n in enumerate(lengths):
        k = np.arange(n, dtype=float)
        parts.append(
            pd.DataFrame(
                {
                    "intersection": "X",
                    "recording": "X/r",
                    "track_id": f"X/r/P{j}",
                    "frame": np.arange(n),
                    "t": k * 0.1001,
                    "x": k,
                    "y": 2 * k,
                    "vx": 1.0,
                    "vy": 2.0,
                    "ax": 0.0,
                    "ay": 0.0,
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


def test_continuation_rows_and_candidates():
    chunks, _ = chunk_tracks(_tracks([149, 148]))  # last chunks: 49 rows (P0), 48 rows (P1)
    bank = HistoryBank.from_chunks(chunks)
    assert list(bank.chunk_id) == ["X/r/P0#0", "X/r/P0#1", "X/r/P1#0", "X/r/P1#1"]  # full only
    assert bank.has_continuation.tolist() == [True, True, True, False]
    np.testing.assert_allclose(bank.continuation[1, :, 0], np.arange(99, 149))  # row 49, then 0..48
    hist, dropped = bank.history(np.array([1, 3]), "continuation")
    assert hist.shape == (1, 50, 4) and dropped == 1
    matched, _ = bank.history(np.array([1, 3]), "matched")
    np.testing.assert_allclose(matched[1, :, 0], np.arange(50, 100))


def test_heading_and_rotation():
    values = np.zeros((2, 50, 6))
    values[0, :, 2:4] = [0.0, 1.0]
    values[1, :, 2:4] = [0.1, 0.0]  # slower than 0.2 m/s: no heading
    h = heading(values)
    assert h[0] == pytest.approx(math.pi / 2) and np.isnan(h[1])
    chunk = np.zeros((1, 3, 4))
    chunk[0, :, 0] = [1.0, 2.0, 3.0]
    chunk[0, :, 2] = 1.0
    out = rotate_about_start(chunk, np.array([math.pi / 2]))
    np.testing.assert_allclose(out[0, :, :2], [[1, 0], [1, 1], [1, 2]], atol=1e-12)
    np.testing.assert_allclose(out[0, :, 2:4], [[0, 1]] * 3, atol=1e-12)


def _turned(chunks: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Each chunk (K, L, 4) rotated about its row 0 (positions) and as vectors (velocities),
    written out here with its rotation matrix."""
    a = np.nan_to_num(angles)
    rot = np.stack(
        [np.stack([np.cos(a), -np.sin(a)], -1), np.stack([np.sin(a), np.cos(a)], -1)], -2
    )
    start = chunks[:, :1, :2]
    pos = np.einsum("kij,klj->kli", rot, chunks[..., :2] - start) + start
    return np.concatenate([pos, np.einsum("kij,klj->kli", rot, chunks[..., 2:4])], axis=2)


def test_the_banks_turned_read_is_the_read_chunks_rotated():
    """``bank.history(index, mode, angles)`` (gathered and turned in one pass) equals the
    chunks read, then :func:`rotate_about_start`, to the last bit, and each chunk's rotation
    matrix applied here, in both modes; the continuation's angles are those of the chunks kept."""
    tracks = _tracks([300, 260, 148])
    tracks["vx"] = np.cos(tracks["t"])  # turning velocities: a rotation moves every column
    bank = HistoryBank.from_chunks(chunk_tracks(tracks)[0])
    index = np.array([4, 0, 7, 2, 5])
    kept = bank.has_continuation[index]
    angles = np.array([0.4, np.nan, -2.0, 1.0, 3.0])
    for mode, turn in (("matched", angles), ("continuation", angles[kept])):
        read, dropped = bank.history(index, mode)
        turned, dropped_turned = bank.history(index, mode, turn)
        np.testing.assert_array_equal(turned, rotate_about_start(read, turn))
        np.testing.assert_allclose(turned, _turned(read, turn), rtol=0, atol=1e-12)
        assert dropped_turned == dropped and turned.shape == read.shape
    assert not kept.all()  # the continuation dropped a chunk


@pytest.mark.parametrize("cv_folds", [None, 10])
def test_test_tracks_never_in_history(cv_folds):
    tracks, chunks, split = sind_sample()
    settings = SelectionSettings(cv_folds=cv_folds, intersections=("Changchun", "Chongqing"))
    evaluated, plan = plan_folds(build_instances(tracks), split, settings)
    for fold, (history, calibration) in plan.items():
        test = set(evaluated.loc[evaluated["fold"] == fold, "track_id"])
        assert not test & history and calibration <= history
        bank = HistoryBank.from_chunks(chunks, history)
        assert not test & set(bank.track_id)
        assert not set(
            split.loc[split["recording"].str.startswith("Tianjin/scenarios"), "track_id"]
        ) & set(bank.track_id)
    if cv_folds:
        assert len(evaluated) == 386 and evaluated.groupby("track_id")["fold"].nunique().max() == 1


def test_fallback_chain():
    chunks, _ = chunk_tracks(_tracks([300, 300]))
    bank = HistoryBank.from_chunks(chunks)
    options = ReachabilityOptions()

    def reach(h):
        return reachable_sets(h, np.zeros(2), steps=5, options=options)

    ok = run_chain(Selection(np.array([0, 1])), bank, "X", "continuation", reach)
    assert ok.status == "ok" and ok.k_used == 2
    none = run_chain(Selection.none("no_data"), bank, "X", "continuation", reach)
    assert none.status == "fallback_history:no_data" and none.k_used == len(
        bank.history(bank.of_intersection("X"), "continuation")[0]
    )
    empty = run_chain(Selection(np.array([], dtype=int)), bank, "Y", "matched", reach)
    assert empty.status == "fallback_physics:no_data" and empty.result is None

    def broken(h):
        raise ValueError("singular")

    assert (
        run_chain(Selection(np.array([0])), bank, "X", "matched", broken).status
        == "fallback_physics:reach_error"
    )

    def not_finite(h):  # sets that are not all finite (tests/reachability/test_batch.py)
        return dataclasses.replace(reach(h), finite=False)

    assert (
        run_chain(Selection(np.array([0])), bank, "X", "matched", not_finite).status
        == "fallback_physics:reach_error"
    )
    other = run_chain(
        Selection(np.array([0])), bank, "Y", "matched", reach, own_intersection_only=True
    )
    assert other.status == "fallback_physics:no_own_intersection_history"  # the bank has no Y


def test_more_folds_than_tracks_is_an_error_naming_both():
    tracks, _, split = sind_sample()
    intersections = ("Changchun", "Chongqing")
    pool = split.loc[split["intersection"].isin(intersections), "track_id"]
    n_tracks = pool.str.replace(r"~\d+$", "", regex=True).nunique()  # the pedestrians, not parts
    instances = build_instances(tracks)
    _, plan = plan_folds(
        instances, split, SelectionSettings(cv_folds=n_tracks, intersections=intersections)
    )
    assert len(plan) == n_tracks  # one pedestrian per fold is the most folds there can be
    with pytest.raises(UserError) as refused:
        plan_folds(instances, split, SelectionSettings(cv_folds=500, intersections=intersections))
    assert f"reachability.cv_folds=500 exceeds the {n_tracks} tracks" in str(refused.value)
