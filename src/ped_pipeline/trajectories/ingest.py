"""Raw recordings → one table of samples, with every bad row or file quarantined, never lost.

Three formats: SinD's ``Ped_smoothed_tracks.csv`` (positions, velocities and accelerations at
dt = 0.1001 s), plain ``xy`` text files (frame, agent id, x, y) that are resampled onto dt, and
``ethucy`` files (:mod:`.ethucy`, frame ped x y on the grid of dt). Ids follow docs/method.md §8.
With ``ingest.kinematics: causal`` (the default) every track's velocities and accelerations are
then recomputed from its positions by :mod:`.kinematics` (only samples ≤ t); with ``dataset``
SinD's columns are kept, xy tracks get a centred Savitzky–Golay filter and ethucy tracks keep the
reader's backward differences.

Files are read line by line: every non-blank line after the header is one row, known by its line
number in the file, and a bad row is quarantined alone; only an unusable header quarantines a whole
file. Every row read is kept, quarantined, or counted in a track listed as dropped.

The parts: the readers :mod:`.sind` and :mod:`.xy` (the resampling is xy's), the line tokeniser
(:mod:`.tokenise`), the quarantine and the row checks both readers share (:mod:`.quarantine`),
track ids (:mod:`.track_ids`) and parameter checks (:mod:`.validators`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from typing import Annotated, Any

import numpy as np
import pandas as pd
from pydantic import Field, SkipValidation

from ped_pipeline.constants import DT  # re-exported as ped_pipeline.trajectories.DT
from ped_pipeline.parameter_model import section

from .ethucy import parse_ethucy
from .kinematics import KINEMATICS, with_causal_kinematics
from .quarantine import InputDataError, Quarantine, Source
from .sind import parse_sind
from .track_ids import intersection_of
from .validators import SettingsError, positive_integer, positive_number
from .xy import parse_xy

logger = logging.getLogger(__name__)

TRACK_COLUMNS = (
    "intersection",
    "recording",
    "track_id",
    "frame",
    "t",
    "x",
    "y",
    "vx",
    "vy",
    "ax",
    "ay",
)
RAW_FORMATS = ("sind", "xy", "ethucy")
PARSERS = {"sind": parse_sind, "xy": parse_xy, "ethucy": parse_ethucy}


@section("ingest", error=SettingsError)
class IngestSettings:
    """How raw recordings are read and which values are physically plausible.

    The top-level parameters ``raw_format``, ``frame_rate``, ``dt``, ``strict`` and the ``ingest``
    group of ``parameters_data_processing.yml`` (docs/data.md). Every value is checked here, once,
    before any file is read.

    The values are checked by ``__post_init__`` (not by type), so that each message names the
    key and where to set it.
    """

    raw_format: Annotated[SkipValidation[str], Field(description="sind, xy or ethucy")] = "sind"
    frame_rate: Annotated[
        SkipValidation[float],
        Field(
            description="frames per second of the files' frame numbers (xy: turns frames into "
            "time; SinD: must agree with the timestamps)"
        ),
    ] = 10.0
    dt: Annotated[
        SkipValidation[float], Field(description="s, the sample period of the output grid")
    ] = DT
    strict: Annotated[
        SkipValidation[bool],
        Field(description="stop at the first bad row or file instead of quarantining it"),
    ] = False
    kinematics: Annotated[
        SkipValidation[str],
        Field(
            description="causal: every track's vx, vy, ax, ay recomputed from its positions with "
            "samples ≤ t only (the slope over causal_window rows); dataset: SinD's columns as "
            "given (they look ahead), xy a centred Savitzky–Golay filter (the paper's choice)"
        ),
    ] = "causal"
    causal_window: Annotated[
        SkipValidation[int],
        Field(
            description="kinematics causal: rows of the least-squares slope (velocity from "
            "positions, acceleration from velocities); lag (W−1)/2 rows"
        ),
    ] = 7
    savgol_window: Annotated[
        SkipValidation[int],
        Field(description="xy with kinematics dataset: centred Savitzky–Golay window (samples)"),
    ] = 7
    savgol_order: Annotated[
        SkipValidation[int],
        Field(description="xy with kinematics dataset: Savitzky–Golay polynomial order"),
    ] = 2
    gap_factor: Annotated[
        SkipValidation[float],
        Field(description="xy only: a frame step above gap_factor × the median step is a gap"),
    ] = 1.5
    max_abs_position: Annotated[
        SkipValidation[float],
        Field(description="m; a row with |x| or |y| above it is quarantined (1e7 admits UTM)"),
    ] = 1.0e7
    max_speed: Annotated[
        SkipValidation[float],
        Field(
            description="m/s; a SinD row with a faster (vx, vy), or an xy row reached and left "
            "faster than this, is quarantined (above the sprint record, 12.4 m/s)"
        ),
    ] = 12.5
    max_acceleration: Annotated[
        SkipValidation[float],
        Field(description="m/s²; a SinD row with a larger (ax, ay) is quarantined"),
    ] = 10.0

    def __post_init__(self) -> None:
        if self.raw_format not in RAW_FORMATS:
            raise SettingsError(f"raw_format={self.raw_format!r}: expected one of {RAW_FORMATS}")
        if not isinstance(self.strict, bool):
            raise SettingsError(f"strict={self.strict!r} must be true or false")
        if self.kinematics not in KINEMATICS:
            raise SettingsError(
                f"ingest.kinematics={self.kinematics!r}: expected one of {KINEMATICS}"
            )
        if positive_integer("ingest.causal_window", self.causal_window) < 2:
            raise SettingsError(
                f"ingest.causal_window={self.causal_window} must be ≥ 2 (a slope needs 2 rows)"
            )
        positive_number("frame_rate", self.frame_rate, "frames per second")
        positive_number("dt", self.dt, "s")
        positive_integer("ingest.savgol_window", self.savgol_window)
        if isinstance(self.savgol_order, bool) or not isinstance(self.savgol_order, int):
            raise SettingsError(f"ingest.savgol_order={self.savgol_order!r} must be an integer")
        if not 0 <= self.savgol_order < self.savgol_window:
            raise SettingsError(
                f"ingest.savgol_order={self.savgol_order} must be ≥ 0 and below "
                f"ingest.savgol_window={self.savgol_window}"
            )
        if positive_number("ingest.gap_factor", self.gap_factor) < 1:
            raise SettingsError(f"ingest.gap_factor={self.gap_factor} must be ≥ 1")
        positive_number("ingest.max_abs_position", self.max_abs_position, "m")
        positive_number("ingest.max_speed", self.max_speed, "m/s")
        positive_number("ingest.max_acceleration", self.max_acceleration, "m/s²")

    @classmethod
    def from_params(  # noqa: PLR0913 (the parameter file's top-level keys, by name)
        cls,
        *,
        raw_format: str,
        frame_rate: float,
        dt: float,
        strict: bool,
        ingest: Mapping[str, Any] | None,
    ) -> IngestSettings:
        """From the top-level parameters and the ``ingest`` group."""
        return cls(
            raw_format=raw_format, frame_rate=frame_rate, dt=dt, strict=strict, **ingest or {}
        )


def ingest_recordings(
    recordings: Mapping[str, Callable[[], str]],
    settings: IngestSettings | None = None,
    *,
    intersections: Mapping[str, Mapping] | None = None,
    suffix: str = "Ped_smoothed_tracks.csv",
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Read every recording into ``tracks`` (docs/method.md §8) and a quarantine table.

    Returns (tracks, quarantine, report). Per recording the report counts the rows read (non-blank
    lines after the header), kept, quarantined, and in tracks dropped whole (xy: too short to
    resample, listed by id), plus samples, tracks and splits; recordings without a pedestrian row
    are listed. rows_in = rows_kept + rows_quarantined + rows in dropped tracks, per recording.
    """
    settings = settings or IngestSettings()
    parse = PARSERS[settings.raw_format]
    quarantine = Quarantine(strict=settings.strict)
    parts, per_recording, dropped = [], {}, {}
    for recording, read in recordings.items():
        file = f"{recording}{suffix}" if suffix.startswith(".") else f"{recording}/{suffix}"
        source = Source(recording, file if suffix else recording, quarantine)
        entries_before = len(quarantine.parts)
        try:
            samples, splits, too_short = parse(read(), source, settings)
        except (OSError, UnicodeDecodeError) as error:
            source.reject_file(f"unreadable: {error}")
            samples, splits, too_short = pd.DataFrame(), 0, {}
        new_entries = quarantine.parts[entries_before:]
        rows_quarantined = source.rows_in if source.whole_file else sum(map(len, new_entries))
        ids = {raw: f"{recording}/{raw}" for raw in too_short}
        dropped.update({ids[raw]: rows for raw, rows in too_short.items()})
        rows_kept = (
            int(samples.drop_duplicates("track_id")["_rows"].sum())
            if "_rows" in samples
            else len(samples)
        )
        per_recording[recording] = {
            "rows_in": source.rows_in,
            "rows_kept": rows_kept,
            "rows_quarantined": rows_quarantined,
            "rows_in_dropped_tracks": int(sum(too_short.values())),
            "samples": len(samples),
            "tracks": int(samples["track_id"].nunique()) if len(samples) else 0,
            "gap_splits": splits,
            "file_quarantined": source.whole_file,
            "dropped_tracks": sorted(ids.values()),
        }
        if len(samples) and settings.kinematics == "causal":
            samples = with_causal_kinematics(samples, settings.dt, settings.causal_window)
        if len(samples):
            samples = samples.assign(
                intersection=intersection_of(recording, intersections),
                recording=recording,
                track_id=recording + "/" + samples["track_id"],
                frame=samples["frame"].astype(np.int64),
            )
            parts.append(samples[list(TRACK_COLUMNS)])
        elif not source.whole_file:
            logger.warning(
                "%s: no pedestrian row to keep (%d rows read)", recording, source.rows_in
            )
        logger.info(
            "ingested %s: %d of %d rows kept, %d quarantined, %d tracks, %d gap splits",
            recording,
            rows_kept,
            source.rows_in,
            rows_quarantined,
            per_recording[recording]["tracks"],
            splits,
        )
    table = quarantine.table()
    if len(table):
        logger.warning(
            "quarantined %d rows/files (%s)",
            len(table),
            ", ".join(f"{r}: {n}" for r, n in table["reason"].value_counts().items()),
        )
    tracks = (
        pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(TRACK_COLUMNS))
    )
    if tracks.empty:
        raise InputDataError(
            f"no valid sample in any of the {len(per_recording)} recording(s); see the "
            "quarantine table:\n" + table.head(20).to_string(index=False)
        )
    totals = {
        key: sum(r[key] for r in per_recording.values())
        for key in ("rows_in", "rows_kept", "rows_quarantined", "rows_in_dropped_tracks")
    }
    report = {
        **totals,
        "kinematics": settings.kinematics,
        "recordings_without_pedestrians": sorted(
            r
            for r, counts in per_recording.items()
            if counts["rows_kept"] == 0 and not counts["file_quarantined"]
        ),
        "dropped_tracks": dropped,
        "recordings": per_recording,
    }
    return tracks.reset_index(drop=True), table, report
