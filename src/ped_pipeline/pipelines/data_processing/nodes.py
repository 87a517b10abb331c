"""Nodes of the data_processing pipeline: thin adapters of ``ped_pipeline.trajectories``."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from ped_pipeline.constants import RAW_TRACK_FILE
from ped_pipeline.selection.regions import intersection_regions, load_regions
from ped_pipeline.selection.settings import RegionSettings
from ped_pipeline.trajectories import (
    ChunkingSettings,
    IngestSettings,
    chunk_tracks,
    drop_stationary,
    ingest_recordings,
    split_report,
    split_tracks,
)
from ped_pipeline.trajectories.context import (
    ContextMap,
    ContextSettings,
    join_context,
    recording_signals,
)
from ped_pipeline.trajectories.filtering import FilterSettings
from ped_pipeline.trajectories.split import SplitSettings

logger = logging.getLogger(__name__)


def check_settings(  # noqa: PLR0913, PLR0917 (a node: Kedro passes its inputs by position)
    raw_format: str,
    frame_rate: float,
    dt: float,
    strict: bool,
    ingest: dict,
    chunking: dict,
) -> tuple[IngestSettings, ChunkingSettings]:
    """The ingest and chunking parameters, checked before any file is read."""
    return (
        IngestSettings.from_params(
            raw_format=raw_format, frame_rate=frame_rate, dt=dt, strict=strict, ingest=ingest
        ),
        ChunkingSettings.from_params(chunking),
    )


def ingest(
    raw_recordings: dict[str, Callable[[], str]],
    settings: IngestSettings,
    intersections: dict,
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Raw recordings → samples of every valid row, the quarantine table and the ingest counts."""
    return ingest_recordings(
        raw_recordings,
        settings,
        intersections=intersections,
        suffix=RAW_TRACK_FILE[settings.raw_format],
    )


def filter_tracks(ingested_tracks: pd.DataFrame, parameters: dict) -> tuple[pd.DataFrame, dict]:
    """Drop stationary tracks (``filter.stationary_rule``, optional ``max_speed_below``)."""
    settings = FilterSettings.from_params(parameters)
    tracks, report = drop_stationary(
        ingested_tracks, settings.stationary_rule, settings.max_speed_below
    )
    logger.info(
        "filter (%s): dropped %d of %d tracks",
        report["rule"],
        report["tracks_dropped"],
        report["tracks_in"],
    )
    return tracks, report


def make_chunks(tracks: pd.DataFrame, settings: ChunkingSettings) -> tuple[pd.DataFrame, dict]:
    """Cut tracks into zero-padded chunks of ``chunk_length`` rows."""
    chunks, report = chunk_tracks(tracks, settings.chunk_length, settings.min_chunk_length)
    logger.info(
        "chunking: %d chunks (%d full, %d padded), %d short chunks dropped "
        "(%d tracks left without a chunk)",
        report["chunks"],
        report["full_chunks"],
        report["padded_chunks"],
        report["short_chunks_dropped"],
        len(report["dropped_tracks"]),
    )
    return chunks, report


def make_split(chunks: pd.DataFrame, parameters: dict) -> tuple[pd.DataFrame, dict]:
    """Assign every chunked track to train, validation or test (by track, stratified by recording)."""
    settings = SplitSettings.from_params(parameters)
    track_split = split_tracks(
        chunks.drop_duplicates("track_id"),
        settings.fractions,
        settings.seed,
        settings.test_recordings,
    )
    report = split_report(track_split, chunks)
    logger.info(
        "split by track: %s tracks, %s chunks (chunk shares %s)",
        report["tracks"],
        report["chunks"],
        report["chunk_share"],
    )
    return track_split, report


def summarise(
    ingest_report: dict,
    quarantine: pd.DataFrame,
    filter_report: dict,
    chunking_report: dict,
    split: dict,
) -> tuple[dict, dict]:
    """One report of every count of the pipeline, and its headline numbers as MLflow metrics.

    ``dropped_tracks`` lists every track dropped whole, by id, with its rows and the reason.
    """
    dropped = {
        **{
            t: {"rows": n, "reason": "too short to resample"}
            for t, n in ingest_report["dropped_tracks"].items()
        },
        **{
            t: {"rows": n, "reason": "stationary"}
            for t, n in filter_report["dropped_tracks"].items()
        },
        **{
            t: {"rows": n, "reason": "shorter than chunking.min_chunk_length"}
            for t, n in chunking_report["dropped_tracks"].items()
        },
    }
    report = {
        "ingest": ingest_report,
        "quarantine": {
            "entries": int(len(quarantine)),
            "by_reason": {str(k): int(v) for k, v in quarantine["reason"].value_counts().items()},
        },
        "filter": filter_report,
        "chunking": chunking_report,
        "split": split,
        "dropped_tracks": dropped,
    }
    metrics = {
        "quarantined": len(quarantine),
        "rows_quarantined": ingest_report["rows_quarantined"],
        "tracks_dropped": len(dropped),
        "tracks_dropped_stationary": filter_report["tracks_dropped"],
        "chunks": chunking_report["chunks"],
        "full_chunks": chunking_report["full_chunks"],
        **{f"tracks_{s}": n for s, n in split["tracks"].items()},
        **{f"chunks_{s}": n for s, n in split["chunks"].items()},
    }
    if ingest_report["recordings_without_pedestrians"]:
        logger.warning(
            "%d recording(s) without a pedestrian row: %s",
            len(ingest_report["recordings_without_pedestrians"]),
            ", ".join(ingest_report["recordings_without_pedestrians"]),
        )
    if dropped:
        logger.info("dropped %d track(s) whole: %s", len(dropped), ", ".join(sorted(dropped)))
    return report, {k: {"value": float(v), "step": 0} for k, v in metrics.items()}


def join_chunk_context(  # noqa: PLR0913, PLR0917 (a node: Kedro passes its inputs by position)
    chunks: pd.DataFrame,
    raw_dir: str,
    dt: float,
    intersections: dict | None,
    context: dict,
    regions: dict,
) -> tuple[pd.DataFrame, dict, dict]:
    """Every chunk's context at its t₀ (signal, region, crosswalk, motion), its counts and metrics.

    Regions as the labeling oracle derives them (``intersections``, ``reachability.regions``), or
    the intersection folder's ``context.regions_file`` below ``raw_dir`` (the demo's); lights from
    each recording's light file (``context.light_files``, ``context.recording_lights``).
    """
    settings = ContextSettings.from_params(context)
    region_settings = RegionSettings.from_params(regions)
    collections = intersection_regions(
        intersections,
        raw_dir,
        sidewalk_width=region_settings.sidewalk_width,
        crosswalk_margin=region_settings.crosswalk_margin,
    )
    for name in sorted(set(chunks["intersection"]) - set(collections)):
        own = Path(raw_dir) / name / settings.regions_file
        if own.is_file():
            collections[name] = load_regions(own)
    maps = {name: ContextMap.from_geojson(c) for name, c in collections.items()}
    recordings = dict(chunks[["recording", "intersection"]].drop_duplicates().to_numpy())
    signals, sources = recording_signals(recordings, raw_dir, settings, dt)
    table, report = join_context(chunks, maps, signals, settings)
    report["light_files"] = sources
    report["maps"] = sorted(maps)
    logger.info(
        "context of %d chunks: signal %s; region %s; motion %s; unknown signal by reason %s",
        report["chunks"],
        report["signal_state"],
        report["region"],
        report["motion"],
        report["signal_unknown_by_reason"],
    )
    metrics = {  # the chunk count itself is data_processing_metrics' (each fact logged once)
        **{f"signal_{k}": v for k, v in report["signal_state"].items()},
        **{f"region_{k}": v for k, v in report["region"].items()},
        **{f"motion_{k}": v for k, v in report["motion"].items()},
    }
    return table, report, {k: {"value": float(v), "step": 0} for k, v in metrics.items()}
