"""An encoder retrained on one fold's history (``evaluation.cv.retrain_encoder: true``).

By default the transformer space of every cross-validation fold uses the one encoder trained on the
environment's train split, which saw most test tracks of the folds (self-supervised, without their
future, but it shaped the space they are queried in): reported as such. With retraining, each fold
trains its own encoder on the fold's history only, with the ``train`` parameters (same core calls
as the train pipeline): training chunks = history tracks of split train or test, validation chunks =
history tracks of split validation; then every chunk is embedded with it (eval mode, unmasked).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ped_pipeline.encoder import TrainSettings, embed_raw_chunks, fit_encoder
from ped_pipeline.selection.clusters import VectorTable
from ped_pipeline.trajectories import chunk_tensor, track_of

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EncoderTraining:
    """Every chunk as arrays, the split of its track, and the ``train`` / ``embed`` settings."""

    chunk_id: np.ndarray
    values: np.ndarray  # (N, L, 6) raw units
    padding: np.ndarray  # (N, L)
    track_id: np.ndarray
    split: np.ndarray
    train_params: Mapping[str, Any]
    embed_batch_size: int = 1024

    @classmethod
    def from_tables(
        cls,
        chunks: pd.DataFrame,
        track_split: pd.DataFrame,
        train_params: Mapping[str, Any],
        embed_batch_size: int = 1024,
    ) -> EncoderTraining:
        ids, values, padding = chunk_tensor(chunks)
        track = track_of(ids)
        split = track_split.set_index("track_id")["split"].reindex(track).to_numpy()
        return cls(ids, values, padding, track, split, dict(train_params), embed_batch_size)


@dataclass
class FoldEncoder:
    """``ClusterResources.fold_embeddings``: history track ids → embeddings of every chunk by an
    encoder trained on those tracks. Training is seeded and deterministic, so each fold's result
    is kept by this object and reused when the same fold is asked again."""

    training: EncoderTraining
    cache: dict[frozenset, VectorTable] = field(default_factory=dict)

    def __call__(self, history_tracks: set) -> VectorTable:
        key = frozenset(history_tracks)
        if key not in self.cache:
            self.cache[key] = _train_and_embed(self.training, history_tracks)
        return self.cache[key]


def _train_and_embed(training: EncoderTraining, history_tracks: set) -> VectorTable:
    params = {**dict(training.train_params), "progress": False}
    in_history = np.isin(training.track_id, np.asarray(sorted(history_tracks), dtype=object))
    validation = in_history & (training.split == "validation")
    train = in_history & ~validation
    if not validation.any() or not train.any():
        raise ValueError(
            f"retrain_encoder: the fold's history has {int(train.sum())} training and "
            f"{int(validation.sum())} validation chunks; both must be > 0"
        )
    fitted = fit_encoder(
        training.values[train],
        training.padding[train],
        training.values[validation],
        training.padding[validation],
        params,
    )
    logger.info(
        "fold encoder: %d train / %d validation chunks, best epoch %d",
        int(train.sum()),
        int(validation.sum()),
        fitted.result.best_epoch,
    )
    config = TrainSettings.from_params(params)
    vectors = embed_raw_chunks(
        fitted.result.model,
        fitted.normaliser,
        training.values,
        training.padding,
        batch_size=training.embed_batch_size,
        device=config.device,
        num_threads=config.num_threads,
    )
    return VectorTable(pd.Index(training.chunk_id.astype(str)), vectors.astype(np.float64))
