"""Train / validation / test by track, stratified by recording, with whole recordings held out."""

from __future__ import annotations

import fnmatch
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import field
from typing import Annotated

import numpy as np
import pandas as pd
from pydantic import Field

from ped_pipeline.parameter_model import section

from .track_ids import base_track_ids

SPLITS = ("train", "validation", "test")


@section("split")
class SplitSettings:
    """The ``split:`` parameters: tracks to train, validation and test."""

    fractions: Annotated[
        dict[str, float], Field(description="of the tracks of each recording, per split")
    ] = field(default_factory=lambda: {"train": 0.7, "validation": 0.2, "test": 0.1})
    seed: Annotated[int, Field(description="the shuffle of each recording's pedestrians")] = 42
    test_recordings: Annotated[
        tuple[str, ...], Field(description="glob patterns of recordings held out whole for test")
    ] = ()

    def __post_init__(self) -> None:
        check_fractions(self.fractions)


def check_fractions(fractions: Mapping[str, float]) -> None:
    """``split.fractions`` names every split once, with non-negative shares summing to 1."""
    if set(fractions) != set(SPLITS):
        raise ValueError(f"split.fractions must name exactly {SPLITS}, got {sorted(fractions)}")
    shares = [float(fractions[s]) for s in SPLITS]
    if min(shares) < 0 or not np.isclose(sum(shares), 1.0):
        raise ValueError(
            f"split.fractions must be non-negative and sum to 1, got {dict(fractions)}"
        )


def split_counts(n_tracks: int, fractions: Sequence[float]) -> np.ndarray:
    """Tracks per split for one recording: floors of n·f, the rest by largest remainder.

    Ties go to the earlier split (train before validation before test), so a recording of one
    track trains, one of two trains twice, and a test track appears from 5 tracks on (10 %).
    """
    exact = n_tracks * np.asarray(fractions, dtype=float)
    counts = np.floor(exact).astype(int)
    remainder = np.round(exact - counts, 9)  # 2 × 0.7 − 1 must tie with 2 × 0.2
    order = np.argsort(-remainder, kind="stable")
    counts[order[: n_tracks - counts.sum()]] += 1
    return counts


def split_tracks(
    tracks: pd.DataFrame,
    fractions: Mapping[str, float],
    seed: int,
    test_recordings: Sequence[str] = (),
) -> pd.DataFrame:
    """One row per track: intersection, recording, track_id, split.

    A pedestrian goes to one split with all its parts (``…/P3``, ``…/P3~1``: a track split at a
    frame gap, :func:`~.track_ids.base_track_ids`), so no part of a test pedestrian trains or is
    history. Each recording's pedestrians are shuffled with a generator seeded by (seed,
    recording name), so a recording's split does not change when other recordings are added.
    Recordings matching a ``test_recordings`` glob go to test whole.
    """
    check_fractions(fractions)
    shares = [float(fractions[s]) for s in SPLITS]
    table = tracks.drop_duplicates("track_id")[["intersection", "recording", "track_id"]]
    table = table.sort_values("track_id").reset_index(drop=True)
    base = base_track_ids(table["track_id"])
    pedestrians = pd.DataFrame({"recording": table["recording"], "base": base}).drop_duplicates()
    pedestrians = pedestrians.sort_values("base").reset_index(drop=True)
    split = np.empty(len(pedestrians), dtype=object)
    for recording, index in pedestrians.groupby("recording", sort=True).indices.items():
        if any(fnmatch.fnmatch(recording, pattern) for pattern in test_recordings):
            split[index] = "test"
            continue
        rng = np.random.default_rng([seed, zlib.crc32(recording.encode())])
        labels = np.repeat(SPLITS, split_counts(len(index), shares))
        split[index[rng.permutation(len(index))]] = labels
    split_of = pd.Series(split, index=pd.MultiIndex.from_frame(pedestrians[["recording", "base"]]))
    keys = pd.MultiIndex.from_arrays([table["recording"], base])
    return table.assign(split=split_of.reindex(keys).to_numpy())


def split_report(track_split: pd.DataFrame, chunks: pd.DataFrame) -> dict:
    """Tracks and chunks per split, and the chunk shares (the paper splits 70/20/10 of chunks)."""
    chunk_split = chunks.drop_duplicates("chunk_id").merge(
        track_split[["track_id", "split"]], on="track_id"
    )
    tracks_per = track_split["split"].value_counts().reindex(SPLITS, fill_value=0)
    chunks_per = chunk_split["split"].value_counts().reindex(SPLITS, fill_value=0)
    return {
        "tracks": {s: int(tracks_per[s]) for s in SPLITS},
        "chunks": {s: int(chunks_per[s]) for s in SPLITS},
        "chunk_share": {
            s: round(float(chunks_per[s] / max(chunks_per.sum(), 1)), 4) for s in SPLITS
        },
        "tracks_per_recording": {
            str(r): {
                s: int(n)
                for s, n in g["split"].value_counts().reindex(SPLITS, fill_value=0).items()
            }
            for r, g in track_split.groupby("recording")
        },
    }
