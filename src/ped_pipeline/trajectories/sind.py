"""SinD's ``Ped_smoothed_tracks.csv`` (positions, velocities and accelerations at dt = 0.1001 s):
pedestrian rows as samples, every bad row quarantined."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pandas as pd

from .quarantine import Source, drop_duplicates_and_time_reversals, numeric_rows, plausible_rows
from .tokenise import field_table, line_fields, numbered_lines
from .track_ids import frame_steps, split_at
from .validators import SettingsError

if TYPE_CHECKING:  # ingest imports this module
    from .ingest import IngestSettings

# SinD's Ped_smoothed_tracks.csv layout (the demo writes it too); agent_type may be absent.
SIND_COLUMNS = (
    "track_id",
    "frame_id",
    "timestamp_ms",
    "agent_type",
    "x",
    "y",
    "vx",
    "vy",
    "ax",
    "ay",
)
SIND_REQUIRED = tuple(c for c in SIND_COLUMNS if c != "agent_type")
SIND_NUMERIC = ("frame_id", "timestamp_ms", "x", "y", "vx", "vy", "ax", "ay")
# A SinD frame_rate may differ this much (relative) from the rate its timestamps give.
FRAME_RATE_TOLERANCE = 0.1


def _check_sind_frame_rate(samples: pd.DataFrame, settings: IngestSettings, file: str) -> None:
    """``frame_rate`` must agree with the rate the file's frame ids and timestamps give."""
    steps = frame_steps(samples)
    seconds = samples.groupby("raw_id", sort=False)["timestamp_ms"].diff() / 1000.0
    rates = (steps / seconds).dropna()
    if rates.empty:
        return
    implied = float(rates.median())
    if abs(settings.frame_rate / implied - 1) > FRAME_RATE_TOLERANCE:
        raise SettingsError(
            f"{file}: frame_rate={settings.frame_rate:g} but its frame ids and timestamps give "
            f"{implied:.4g} frames/s; set frame_rate={implied:.4g} (SinD: 10) or leave its default"
        )


def parse_sind(
    text: str, source: Source, settings: IngestSettings
) -> tuple[pd.DataFrame, int, dict]:
    """One SinD ``Ped_smoothed_tracks.csv`` → samples (raw_id, frame, t, x … ay), the gap splits, and
    no track too short (SinD is not resampled: every row kept is a sample)."""
    lines, texts = numbered_lines(text)
    if not texts:
        source.reject_file("empty file")
        return pd.DataFrame(), 0, {}
    header = line_fields(texts[0], comma=True)
    source.rows_in = len(texts) - 1
    missing = [c for c in SIND_REQUIRED if c not in header]
    twice = sorted({c for c in header if header.count(c) > 1})
    if missing or twice:
        source.reject_file(
            f"missing columns: {', '.join(missing)}" if missing else f"columns twice: {twice}"
        )
        return pd.DataFrame(), 0, {}
    rows = field_table(texts[1:], lines[1:], header, True, source)
    if "agent_type" in rows.columns:
        other = rows["agent_type"].str.strip().ne("pedestrian").to_numpy()
        rows = source.reject(rows, other, "agent_type is not pedestrian")
    rows = rows.rename(columns={"track_id": "raw_id"})[["raw_id", *SIND_NUMERIC, "_line"]]
    rows["raw_id"] = rows["raw_id"].str.strip()
    samples = numeric_rows(rows, SIND_NUMERIC, source).rename(columns={"frame_id": "frame"})
    samples = plausible_rows(samples, "frame_id", settings, source)
    if samples.empty:
        return pd.DataFrame(), 0, {}
    samples = drop_duplicates_and_time_reversals(samples, "timestamp_ms", source)
    _check_sind_frame_rate(samples, settings, source.file)
    samples["t"] = samples.pop("timestamp_ms") / 1000.0
    gaps = (frame_steps(samples) > 1).to_numpy()
    samples["track_id"] = split_at(samples, gaps)
    return samples, int(gaps.sum()), {}
