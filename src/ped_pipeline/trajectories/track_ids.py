"""Track ids: the parts of a track split at a frame gap (``<id>``, ``<id>~1`` …), their base
pedestrian, and the intersection of a recording (docs/method.md §8)."""

from __future__ import annotations

import fnmatch
from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

PART_SEPARATOR = "~"  # a track split at a frame gap: <id>, <id>~1, <id>~2 …


def intersection_of(recording: str, intersections: Mapping[str, Mapping] | None) -> str:
    """The place whose coordinates ``recording`` shares: a conf entry listing it, else its first folder."""
    for name, entry in (intersections or {}).items():
        if any(
            fnmatch.fnmatch(recording, pattern) for pattern in (entry or {}).get("recordings", [])
        ):
            return name
    return recording.split("/", maxsplit=1)[0]


def split_at(samples: pd.DataFrame, breaks: np.ndarray) -> pd.Series:
    """Track ids with a part suffix after each row where ``breaks`` is True.

    ``samples`` is sorted by (raw_id, frame). The first part keeps the raw id, later parts are
    ``<id>~1``, ``<id>~2`` …
    """
    part = pd.Series(np.asarray(breaks, dtype=int), index=samples.index)
    part = part.groupby(samples["raw_id"], sort=False).cumsum()
    return samples["raw_id"].where(part == 0, samples["raw_id"] + PART_SEPARATOR + part.astype(str))


def base_track_ids(track_ids: Iterable[str]) -> np.ndarray:
    """The base pedestrian of each track id: ``…/P3~1`` and ``…/P3~2`` (the parts of a track split
    at a frame gap, :func:`split_at`) → ``…/P3``; an id without a part suffix is its own base."""
    ids = pd.Series(list(track_ids), dtype=object)
    return ids.str.replace(rf"{PART_SEPARATOR}\d+$", "", regex=True).to_numpy(dtype=object)


def frame_steps(samples: pd.DataFrame) -> pd.Series:
    """Each row's frame step from its predecessor in its raw track (NaN at a track's first row)."""
    return samples.groupby("raw_id", sort=False)["frame"].diff()
