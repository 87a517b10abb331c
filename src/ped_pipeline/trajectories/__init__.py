"""Pedestrian tracks: ingest, quarantine, filtering, chunking and the split by track (no Kedro)."""

from ped_pipeline.trajectories.chunking import (
    CHUNK_COLUMNS,
    FEATURES,
    ChunkingSettings,
    chunk_tensor,
    chunk_tracks,
    track_of,
)
from ped_pipeline.trajectories.filtering import drop_stationary, stationary_tracks
from ped_pipeline.trajectories.ingest import DT, TRACK_COLUMNS, IngestSettings, ingest_recordings
from ped_pipeline.trajectories.quarantine import InputDataError
from ped_pipeline.trajectories.split import SPLITS, split_counts, split_report, split_tracks
from ped_pipeline.trajectories.standardise import Standardiser
from ped_pipeline.trajectories.track_ids import base_track_ids, intersection_of
from ped_pipeline.trajectories.validators import SettingsError

__all__ = [
    "CHUNK_COLUMNS",
    "DT",
    "FEATURES",
    "SPLITS",
    "TRACK_COLUMNS",
    "ChunkingSettings",
    "IngestSettings",
    "Standardiser",
    "InputDataError",
    "SettingsError",
    "base_track_ids",
    "chunk_tensor",
    "chunk_tracks",
    "drop_stationary",
    "ingest_recordings",
    "intersection_of",
    "split_counts",
    "split_report",
    "split_tracks",
    "stationary_tracks",
    "track_of",
]
