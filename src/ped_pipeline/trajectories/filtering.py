"""Drop falsely detected pedestrians: tracks that never move."""

from __future__ import annotations

from typing import Annotated

import numpy as np
import pandas as pd
from pydantic import Field

from ped_pipeline.parameter_model import section

STATIONARY_RULES = ("both", "either")


@section("filter")
class FilterSettings:
    """The ``filter:`` parameters: which tracks are falsely detected pedestrians."""

    stationary_rule: Annotated[
        str,
        Field(
            description="both (paper text): drop a track whose vx and vy are all exactly 0; "
            "either: whose vx or vy is (the reference code)"
        ),
    ] = "both"
    max_speed_below: Annotated[
        float | None,
        Field(description="optional (m/s): also drop tracks whose speed never reaches this"),
    ] = None

    def __post_init__(self) -> None:
        check_rule(self.stationary_rule)


def check_rule(rule: str) -> None:
    if rule not in STATIONARY_RULES:
        raise ValueError(f"filter.stationary_rule={rule!r}: expected one of {STATIONARY_RULES}")


def stationary_tracks(
    tracks: pd.DataFrame, rule: str = "both", max_speed_below: float | None = None
) -> pd.Series:
    """Boolean per track_id: True for a track to drop.

    ``both`` (the paper's text): every vx and every vy is exactly 0. ``either`` (the reference
    code): every vx or every vy is exactly 0. ``max_speed_below`` (optional): also drop tracks whose
    speed never reaches that value (m/s).
    """
    check_rule(rule)
    moving = tracks[["vx", "vy"]].ne(0).groupby(tracks["track_id"], sort=False).any()
    drop = ~(moving["vx"] | moving["vy"]) if rule == "both" else ~(moving["vx"] & moving["vy"])
    if max_speed_below is not None:
        speed = pd.Series(np.hypot(tracks["vx"], tracks["vy"]).to_numpy(), index=tracks.index)
        drop |= speed.groupby(tracks["track_id"], sort=False).max() < max_speed_below
    return drop


def drop_stationary(
    tracks: pd.DataFrame, rule: str = "both", max_speed_below: float | None = None
) -> tuple[pd.DataFrame, dict]:
    """``tracks`` without stationary tracks, and what was dropped (track id → rows)."""
    drop = stationary_tracks(tracks, rule, max_speed_below)
    dropped = drop[drop].index
    kept = tracks[~tracks["track_id"].isin(dropped)].reset_index(drop=True)
    report = {
        "rule": rule,
        "max_speed_below": max_speed_below,
        "tracks_in": int(len(drop)),
        "tracks_dropped": int(drop.sum()),
        "rows_dropped": int(len(tracks) - len(kept)),
        "dropped_tracks": {
            str(t): int(n)
            for t, n in tracks.loc[tracks["track_id"].isin(dropped), "track_id"]
            .value_counts()
            .sort_index()
            .items()
        },
    }
    return kept, report
