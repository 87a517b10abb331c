"""Evaluation instances (docs/method.md §6, §8).

An instance is a test track's full chunk i such that at least ``horizon`` rows follow its last row.
p₀, v₀ are the position and measured velocity of that last row (track row 50·i + 49); the truth at
step k = 1 … horizon is the track row k steps later, compared with R_k (no off-by-one). Every
instance has a truth at every step, so the denominator of the inclusion at step k is the number of
instances, at every k.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from ped_pipeline.trajectories import base_track_ids

CHUNK_LENGTH = 50
HORIZON = 48
INSTANCE_COLUMNS = (
    "instance_id",
    "chunk_id",
    "intersection",
    "recording",
    "track_id",
    "chunk_index",
    "frame",
    "t",
    "p0_x",
    "p0_y",
    "v0_x",
    "v0_y",
    "truth_x",
    "truth_y",
)


def build_instances(
    tracks: pd.DataFrame,
    test_tracks: Iterable[str] | None = None,
    chunk_length: int = CHUNK_LENGTH,
    horizon: int = HORIZON,
) -> pd.DataFrame:
    """One row per instance of the ``test_tracks`` (all tracks when None), vectorised.

    Args:
        tracks: the ``tracks`` table (docs/method.md §8); rows of a track are ordered by frame here.
        test_tracks: track ids whose instances are wanted.
        chunk_length: rows per chunk (50).
        horizon: steps of truth required after p₀ (48 = 4.8 s).

    Returns:
        Columns :data:`INSTANCE_COLUMNS`; ``instance_id`` = the chunk id of the observed chunk,
        ``frame``/``t`` those of p₀, ``truth_x``/``truth_y`` lists of ``horizon`` positions.
    """
    missing = {"track_id", "frame", "x", "y", "vx", "vy"} - set(tracks.columns)
    if missing:
        raise ValueError(f"tracks lacks columns {sorted(missing)}")
    data = tracks
    if test_tracks is not None:
        data = data[data["track_id"].isin(list(test_tracks))]
    data = data.sort_values(["track_id", "frame"], kind="stable").reset_index(drop=True)
    if data.empty:
        return _empty()
    row = data.groupby("track_id", sort=False).cumcount().to_numpy()
    length = data.groupby("track_id", sort=False)["frame"].transform("size").to_numpy()
    last_row = (row % chunk_length == chunk_length - 1) & (row + horizon <= length - 1)
    at = np.flatnonzero(last_row)
    if at.size == 0:
        return _empty()
    ahead = at[:, None] + np.arange(1, horizon + 1)[None, :]  # (N, horizon), same track by design
    xy = data[["x", "y"]].to_numpy(dtype=np.float64)
    chunk_index = row[at] // chunk_length
    track_id = data["track_id"].to_numpy()[at]
    chunk_id = pd.Series(track_id).astype(str) + "#" + pd.Series(chunk_index).astype(str)
    out = pd.DataFrame(
        {
            "instance_id": chunk_id.to_numpy(),
            "chunk_id": chunk_id.to_numpy(),
            "intersection": data["intersection"].to_numpy()[at] if "intersection" in data else "",
            "recording": data["recording"].to_numpy()[at] if "recording" in data else "",
            "track_id": track_id,
            "chunk_index": chunk_index.astype(np.int64),
            "frame": data["frame"].to_numpy()[at].astype(np.int64),
            "t": data["t"].to_numpy(dtype=np.float64)[at] if "t" in data else np.nan,
            "p0_x": xy[at, 0],
            "p0_y": xy[at, 1],
            "v0_x": data["vx"].to_numpy(dtype=np.float64)[at],
            "v0_y": data["vy"].to_numpy(dtype=np.float64)[at],
        }
    )
    out["truth_x"] = list(xy[ahead, 0])
    out["truth_y"] = list(xy[ahead, 1])
    return out


def _empty() -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series(dtype=object) for c in INSTANCE_COLUMNS})


def instance_arrays(instances: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """p₀ (N, 2), v₀ (N, 2) and the truth (N, horizon, 2) of an instances table."""
    p0 = instances[["p0_x", "p0_y"]].to_numpy(dtype=np.float64)
    v0 = instances[["v0_x", "v0_y"]].to_numpy(dtype=np.float64)
    if len(instances) == 0:
        return p0.reshape(0, 2), v0.reshape(0, 2), np.zeros((0, HORIZON, 2))
    truth = np.stack(
        [np.stack(instances["truth_x"].to_numpy()), np.stack(instances["truth_y"].to_numpy())],
        axis=-1,
    )
    return p0, v0, truth.astype(np.float64)


def observed_chunks(chunks: pd.DataFrame, chunk_ids: Iterable[str]) -> dict[str, np.ndarray]:
    """chunk_id → its rows (L, 6): x, y, vx, vy, ax, ay, for the chunks ``chunk_ids`` name (L: the
    chunk length of ``chunks``)."""
    needed = chunks[chunks["chunk_id"].isin(chunk_ids)].sort_values(
        ["track_id", "chunk_index", "step"], kind="stable"
    )
    length = int(chunks["step"].max()) + 1 if len(chunks) else CHUNK_LENGTH
    values = (
        needed[["x", "y", "vx", "vy", "ax", "ay"]].to_numpy(dtype=np.float64).reshape(-1, length, 6)
    )
    return dict(zip(needed["chunk_id"].to_numpy()[::length], values, strict=True))


def assign_folds(track_ids: Iterable[str], n_folds: int, seed: int) -> pd.Series:
    """Cross-validation folds by track: ``track_id → fold`` (0 … n_folds − 1).

    The parts of a track split at a frame gap (``…/P3~1``) share the fold of ``…/P3``, so no part of
    a pedestrian is ever history for another part. The base tracks are shuffled with ``seed`` and
    dealt round-robin, so fold sizes differ by at most one track.
    """
    if int(n_folds) < 2:
        raise ValueError(f"cv_folds must be an integer ≥ 2 (or null for no CV), got {n_folds!r}")
    ids = pd.Series(sorted(set(track_ids)), dtype=object)
    base = pd.Series(base_track_ids(ids), dtype=object)
    unique = np.array(sorted(base.unique()), dtype=object)
    order = np.random.default_rng(seed).permutation(len(unique))
    fold_of_base = pd.Series(np.empty(len(unique), dtype=np.int64), index=unique)
    fold_of_base.iloc[order] = np.arange(len(unique)) % int(n_folds)
    return pd.Series(fold_of_base.reindex(base).to_numpy(), index=ids.to_numpy(), name="fold")
