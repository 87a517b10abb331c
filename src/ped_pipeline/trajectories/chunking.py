"""Tracks → consecutive, non-overlapping chunks of fixed length, the remainder zero-padded."""

from __future__ import annotations

from typing import Annotated

import numpy as np
import pandas as pd
from pydantic import Field, SkipValidation

from ped_pipeline.parameter_model import section
from ped_pipeline.trajectories.validators import SettingsError, positive_integer

FEATURES = ("x", "y", "vx", "vy", "ax", "ay")
CHUNK_SEPARATOR = "#"  # chunk_id = track_id#chunk_index


def track_of(chunk_ids) -> np.ndarray:
    """The track id of each chunk id (``track_id#chunk_index``), as an object array."""
    ids = np.asarray(chunk_ids, dtype=object).reshape(-1)
    return np.array([str(c).rsplit(CHUNK_SEPARATOR, 1)[0] for c in ids], dtype=object)


CHUNK_COLUMNS = (
    "chunk_id",
    "intersection",
    "recording",
    "track_id",
    "chunk_index",
    "step",
    "frame",
    "t",
    *FEATURES,
    "is_padding",
)


@section("chunking", error=SettingsError)
class ChunkingSettings:
    """The ``chunking`` parameters (docs/data.md), checked once, before any data are read; the
    values are checked here (not by type) so that each message names the key and what to set."""

    chunk_length: Annotated[
        SkipValidation[int], Field(description="d_c, rows per chunk (50 = 4.9 s)")
    ] = 50
    min_chunk_length: Annotated[
        SkipValidation[int],
        Field(
            description="a last chunk with fewer real rows is dropped (listed in the report); at "
            "most chunk_length, else every chunk would be dropped"
        ),
    ] = 2

    def __post_init__(self) -> None:
        positive_integer("chunking.chunk_length", self.chunk_length)
        positive_integer("chunking.min_chunk_length", self.min_chunk_length)
        if self.min_chunk_length > self.chunk_length:
            raise SettingsError(
                f"chunking.min_chunk_length={self.min_chunk_length} is above "
                f"chunking.chunk_length={self.chunk_length}: every chunk would be dropped; "
                "set min_chunk_length ≤ chunk_length"
            )


def chunk_tracks(
    tracks: pd.DataFrame, chunk_length: int = 50, min_chunk_length: int = 2
) -> tuple[pd.DataFrame, dict]:
    """Cut every track from its first sample into chunks of ``chunk_length`` rows.

    The last chunk of a track is padded to full length (``is_padding`` True, features 0, frame −1,
    t NaN); a last chunk with fewer than ``min_chunk_length`` real rows is dropped. The report lists
    by id the tracks left without a chunk (id → rows) and the short chunks dropped from tracks that
    keep others (chunk id → rows).
    """
    ChunkingSettings(chunk_length, min_chunk_length)
    ordered = tracks.sort_values(["track_id", "frame"], kind="stable").reset_index(drop=True)
    row = ordered.groupby("track_id", sort=False).cumcount().to_numpy()
    ordered["chunk_index"] = row // chunk_length
    ordered["step"] = row % chunk_length
    real_rows = ordered.groupby(["track_id", "chunk_index"], sort=False).size()
    short = real_rows[real_rows < min_chunk_length]
    keep = real_rows[real_rows >= min_chunk_length]
    kept_tracks = set(keep.index.get_level_values("track_id"))
    short_of_kept = short.index.get_level_values("track_id").isin(kept_tracks)

    # Full grid of (chunk, step): every kept chunk gets chunk_length rows.
    keys = keep.index.to_frame(index=False)
    grid = keys.loc[keys.index.repeat(chunk_length)].reset_index(drop=True)
    grid["step"] = np.tile(np.arange(chunk_length), len(keys))
    chunks = grid.merge(ordered, on=["track_id", "chunk_index", "step"], how="left")
    chunks["is_padding"] = chunks["frame"].isna()
    meta = ordered.drop_duplicates("track_id").set_index("track_id")[["intersection", "recording"]]
    chunks["intersection"] = meta["intersection"].reindex(chunks["track_id"]).to_numpy()
    chunks["recording"] = meta["recording"].reindex(chunks["track_id"]).to_numpy()
    chunks[list(FEATURES)] = chunks[list(FEATURES)].fillna(0.0)
    chunks["frame"] = chunks["frame"].fillna(-1).astype(np.int64)
    chunks["chunk_id"] = chunks["track_id"] + CHUNK_SEPARATOR + chunks["chunk_index"].astype(str)
    chunks["chunk_index"] = chunks["chunk_index"].astype(np.int64)
    chunks["step"] = chunks["step"].astype(np.int64)
    padded = chunks.groupby("chunk_id", sort=False)["is_padding"].any()
    report = {
        "chunk_length": chunk_length,
        "min_chunk_length": min_chunk_length,
        "tracks": int(ordered["track_id"].nunique()),
        "chunks": int(len(keep)),
        "full_chunks": int((~padded).sum()),
        "padded_chunks": int(padded.sum()),
        "short_chunks_dropped": int(len(short)),
        "rows_in_dropped_chunks": int(short.sum()),
        "dropped_tracks": {
            str(t): int(n) for (t, _), n in short[~short_of_kept].sort_index().items()
        },
        "dropped_chunks": {
            f"{t}#{i}": int(n) for (t, i), n in short[short_of_kept].sort_index().items()
        },
    }
    return chunks[list(CHUNK_COLUMNS)], report


def chunk_tensor(chunks: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The chunks table as arrays: ids (N,), values (N, L, 6) in FEATURES order, padding (N, L).

    Chunks keep the table's order; the table must hold every step of every chunk (as
    ``chunk_tracks`` makes it).
    """
    if chunks.empty:
        raise ValueError("chunk_tensor: the chunks table is empty")
    ordered = (
        chunks
        if _is_grouped(chunks)
        else chunks.sort_values(["track_id", "chunk_index", "step"], kind="stable")
    )
    length = _length(ordered)
    if len(ordered) % length:
        raise ValueError(
            f"chunk_tensor: {len(ordered)} rows are not whole chunks of {length} steps"
        )
    ids = ordered["chunk_id"].to_numpy()[::length]
    values = (
        ordered[list(FEATURES)].to_numpy(dtype=np.float64).reshape(len(ids), length, len(FEATURES))
    )
    padding = ordered["is_padding"].to_numpy(dtype=bool).reshape(len(ids), length)
    return ids, values, padding


def _length(chunks: pd.DataFrame) -> int:
    return int(chunks["step"].max()) + 1 if len(chunks) else 0


def _is_grouped(chunks: pd.DataFrame) -> bool:
    """True when the rows are already chunk by chunk with steps 0..L−1 in order."""
    length = _length(chunks)
    if length == 0 or len(chunks) % length:
        return False
    steps = chunks["step"].to_numpy().reshape(-1, length)
    ids = chunks["chunk_id"].to_numpy().reshape(-1, length)
    return bool((steps == np.arange(length)).all() and (ids == ids[:, :1]).all())
