"""Nodes of the replay pipeline: thin adapters of ``ped_pipeline.predict.replay``."""

from __future__ import annotations

import io
from typing import Any

import pandas as pd
from PIL import Image

from ped_pipeline.errors import UserError
from ped_pipeline.predict.predictor import Predictor
from ped_pipeline.predict.replay import (
    ReplaySettings,
    busiest_test_recording,
    replay_figure,
    replay_gif,
    replay_recording,
)


def replay_node(
    predictor: Predictor, tracks: pd.DataFrame, track_split: pd.DataFrame, replay: dict
) -> tuple[pd.DataFrame, dict[str, Any], Any, Any, Image.Image]:
    """Replay ``replay.recording`` of ``tracks`` (default: the recording with the most test
    tracks) through the run's predictor: the latency table, its summary, the plotly figure
    (twice: its JSON and the standalone HTML) and the GIF (a multi-frame image, written with
    ``save_all``)."""
    settings = ReplaySettings.from_params(replay)
    recording = settings.recording or busiest_test_recording(tracks, track_split)
    rows = tracks[tracks["recording"] == recording]
    if rows.empty:
        known = sorted(tracks["recording"].unique())
        raise UserError(
            f"replay.recording={recording!r} is not a recording of tracks; it has "
            + ", ".join(known[:10])
        )
    result = replay_recording(
        predictor,
        rows,
        intersection=str(rows["intersection"].iloc[0]),
        start_s=settings.from_s,
        end_s=settings.to_s,
        span_s=settings.span_s,
        methods=settings.methods,
        level=settings.level,
        realtime=settings.realtime,
        budget_ms=settings.budget_ms,
        threads=settings.threads,
    )
    figure = replay_figure(result)
    summary = {"recording": recording, **result.summary()}
    return result.latency, summary, figure, figure, Image.open(io.BytesIO(replay_gif(result)))
