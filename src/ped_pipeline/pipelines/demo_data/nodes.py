"""Nodes of the demo_data pipeline: thin adapters of ``ped_pipeline.demo``."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import pandas as pd

from ped_pipeline.demo import DemoConfig, chunk_ground_truth, generate_demo, is_demo_folder
from ped_pipeline.errors import UserError
from ped_pipeline.trajectories.sind import SIND_COLUMNS

logger = logging.getLogger(__name__)

KEDRO_ONLY = ("output_dir",)  # demo parameters that steer the pipeline, not the generator


def generate_demo_data(
    demo: Mapping[str, Any],
) -> tuple[pd.DataFrame, dict[str, pd.DataFrame], dict]:
    """``demo:`` parameters → the demo's samples with ground truth (one row per sample), one
    SinD traffic-light table per recording (key = recording, e.g. ``Demo/demo_001``) and the
    intersection's regions (GeoJSON FeatureCollection)."""
    config = DemoConfig.from_params({k: v for k, v in demo.items() if k not in KEDRO_ONLY})
    data = generate_demo(config)
    counts = data.pedestrians["behaviour"].value_counts().sort_index()
    logger.info(
        "demo: %d pedestrians in %d recordings, %d samples (%s)",
        len(data.pedestrians),
        len(data.traffic_lights),
        len(data.tracks),
        ", ".join(f"{b} {n}" for b, n in counts.items()),
    )
    return data.tracks, data.traffic_lights, data.regions


def demo_recordings(
    demo_tracks: pd.DataFrame, raw_dir: str, output_dir: str
) -> dict[str, pd.DataFrame]:
    """The demo's recordings in SinD's ``Ped_smoothed_tracks.csv`` columns, keyed by recording.

    They are written to ``raw_dir`` (``raw_recordings``), so ``raw_dir`` must be the demo's
    ``output_dir``: the demo never writes among a user's recordings (the project's inputs hook
    stops such a run before it starts; this guards a direct call).
    """
    if not is_demo_folder(raw_dir, output_dir):
        raise UserError(
            f"raw_dir={raw_dir} is not the demo folder {output_dir}: the demo pipelines write only "
            "there; drop --params=raw_dir to process the demo, or run without demo_data"
        )
    sind = demo_tracks.rename(
        columns={"track_id": "project_track_id", "raw_id": "track_id", "frame": "frame_id"}
    ).assign(agent_type="pedestrian")
    return {
        str(recording): part[list(SIND_COLUMNS)].reset_index(drop=True)
        for recording, part in sind.groupby("recording", sort=True)
    }


def demo_ground_truth(
    demo_tracks: pd.DataFrame, chunking: Mapping[str, Any]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Ground truth per frame (track_id, frame, phase, behaviour, arm) and per chunk (chunk_id,
    track_id, chunk_index, majority phase, its share, oracle_label, behaviour, n_frames), chunked
    as ``chunking`` (the data_processing parameters) chunks the tracks."""
    frames = demo_tracks[["track_id", "frame", "phase", "behaviour", "arm"]].reset_index(drop=True)
    chunks = chunk_ground_truth(
        frames, int(chunking["chunk_length"]), int(chunking.get("min_chunk_length", 2))
    )
    return frames, chunks
