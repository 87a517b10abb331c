"""Nodes of the embed pipeline: thin adapters of ``ped_pipeline.encoder``."""

from __future__ import annotations

import logging
import time

import pandas as pd

from ped_pipeline.encoder import Normaliser, TrajectoryEncoder, embed_raw_chunks
from ped_pipeline.encoder.embed import EmbedSettings
from ped_pipeline.trajectories import chunk_tensor

logger = logging.getLogger(__name__)


def embed_all_chunks(
    model: TrajectoryEncoder, normalisation: dict, chunks: pd.DataFrame, parameters: dict
) -> pd.DataFrame:
    """One row per chunk: chunk_id and the embedding e0..e{d-1} (float32), in chunk order.

    Eval mode, nothing masked, mean over the non-padded steps: the same model and chunks give the
    same table on every run.
    """
    settings = EmbedSettings.from_params(parameters)
    ids, values, padding = chunk_tensor(chunks)
    if values.shape[1] != model.config.max_len:
        raise ValueError(
            f"chunks have {values.shape[1]} steps, the encoder was trained on "
            f"{model.config.max_len}"
        )
    started = time.perf_counter()
    vectors = embed_raw_chunks(
        model,
        Normaliser.from_dict(normalisation),
        values,
        padding,
        batch_size=settings.batch_size,
        device=settings.device,
        num_threads=settings.num_threads,
    )
    logger.info("embedded %d chunks in %.2f s", len(ids), time.perf_counter() - started)
    table = pd.DataFrame(vectors, columns=[f"e{i}" for i in range(vectors.shape[1])])
    table.insert(0, "chunk_id", ids)
    return table
